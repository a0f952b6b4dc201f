"""A learned task as a directory of plain, versioned files (no pickle).

Layout (``model.json`` is the manifest; every other file is named in it)::

    model.json            format "lfd.task_model", version, task, seed, config, demonstrations
    demonstrations/       each demonstration as a rosbag2 MCAP bag (lfd_data.bags), so the model is self-contained
    segmentation.json     BP-AR-HMM segmentation with coordinate frames (lfd_data.Segmentation)
    frames.json           the frame decision of every segment (cluster sizes that decided it)
    dmps.json             one DMP per segment (exemplar), keyed "<demo_id>:<arm>:<start>-<end>"
    fsa_basic.json        FSA before semantic splitting (lfd_fsa)
    fsa.json              FSA after semantic splitting
    *.dot, *.png          pictures: segmentation (thesis Fig. 4.4 style), FSA before/after (Fig. 5.3 style)
"""
from __future__ import annotations

import json
import pathlib
from dataclasses import dataclass, field
from typing import Any

from lfd_data import ARM_NAMES, DataError, Demonstration, Segment, Segmentation
from lfd_data.bags import read_demonstration, write_demonstration_bag

MODEL_FORMAT = "lfd.task_model"
MODEL_VERSION = 1


def exemplar_key(segment: Segment) -> str:
    """The key of a segment's DMP in ``dmps.json``."""
    return f"{segment.demo_id}:{ARM_NAMES[segment.arm]}:{segment.start}-{segment.end}"


@dataclass
class TaskModel:
    """Everything replay needs: demonstrations, segmentation with frames, DMPs, FSAs."""

    task_name: str
    demonstrations: list[Demonstration]
    segmentation: Segmentation
    frame_decisions: list[dict]
    dmps: dict[str, dict]
    fsa_basic: Any            # lfd_fsa.Fsa
    fsa_split: Any            # lfd_fsa.Fsa
    seed: int = 0
    config: dict = field(default_factory=dict)
    pictures: dict[str, str] = field(default_factory=dict)

    def demonstration(self, demo_id: str) -> Demonstration:
        for d in self.demonstrations:
            if d.demo_id == demo_id:
                return d
        raise DataError(f"model has no demonstration {demo_id!r}")

    @property
    def object_ids(self) -> list[str]:
        return list(self.demonstrations[0].object_ids) if self.demonstrations else []

    # -- files ------------------------------------------------------------------------------
    def save(self, model_dir: str | pathlib.Path, overwrite: bool = False, atomic: bool = True) -> pathlib.Path:
        """Write the model folder; with ``atomic`` it is built aside and swapped in when complete
        (lfd_data.atomic.directory_aside), so a failure leaves an old model as it was."""
        root = pathlib.Path(model_dir)
        if (root / "model.json").exists() and not overwrite:
            raise DataError(f"{root} already holds a model; choose another directory or allow overwriting")
        if atomic:
            from lfd_data.atomic import directory_aside

            if root.is_dir() and any(root.iterdir()) and not (root / "model.json").exists():
                raise DataError(f"{root} is not empty and holds no model; choose an empty or new folder")

            root.parent.mkdir(parents=True, exist_ok=True)
            with directory_aside(root) as staged:
                self.save(staged, overwrite=True, atomic=False)
            return root
        root.mkdir(parents=True, exist_ok=True)
        demo_dir = root / "demonstrations"
        demo_dir.mkdir(exist_ok=True)
        demos = []
        for d in self.demonstrations:
            target = demo_dir / d.demo_id
            if target.exists():
                if not overwrite:
                    raise DataError(f"{target} exists already")
                import shutil

                shutil.rmtree(target)
            write_demonstration_bag(target, d)
            demos.append({"demo_id": d.demo_id, "bag": f"demonstrations/{d.demo_id}", "source_bag": d.source_bag,
                          "num_steps": d.num_steps, "is_correction": d.is_correction})
        self.segmentation.save(str(root / "segmentation.json"))
        _write_json(root / "frames.json", {"format": "lfd.frame_decisions", "version": 1, "decisions": self.frame_decisions})
        _write_json(root / "dmps.json", {"format": "lfd.dmps", "version": 1, "dmps": self.dmps})
        self.fsa_basic.save(str(root / "fsa_basic.json"))
        self.fsa_split.save(str(root / "fsa.json"))
        _write_json(root / "model.json", {
            "format": MODEL_FORMAT, "version": MODEL_VERSION, "task_name": self.task_name, "seed": self.seed,
            "config": self.config, "demonstrations": demos, "pictures": self.pictures,
            "files": {"segmentation": "segmentation.json", "frames": "frames.json", "dmps": "dmps.json",
                      "fsa_basic": "fsa_basic.json", "fsa": "fsa.json"},
        })
        return root

    @classmethod
    def load(cls, model_dir: str | pathlib.Path) -> "TaskModel":
        from lfd_fsa import Fsa

        root = pathlib.Path(model_dir)
        manifest = _read_json(root / "model.json", what="model manifest")
        if manifest.get("format") != MODEL_FORMAT:
            raise DataError(f"{root / 'model.json'} is not an lfd task model (format {manifest.get('format')!r})")
        if int(manifest.get("version", 0)) > MODEL_VERSION:
            raise DataError(f"model version {manifest['version']} is newer than this lfd supports ({MODEL_VERSION})")
        files = manifest["files"]
        try:
            demos = [read_demonstration(root / d["bag"]) for d in manifest["demonstrations"]]
        except KeyError as exc:
            raise DataError(f"model manifest lacks {exc}") from exc
        for d, entry in zip(demos, manifest["demonstrations"]):
            d.source_bag = entry.get("source_bag", d.source_bag)
        segmentation = Segmentation.load(str(root / files["segmentation"]))
        segmentation.check_matches(demos)
        frames = _read_json(root / files["frames"], what="frame decisions").get("decisions", [])
        dmps = _read_json(root / files["dmps"], what="DMPs").get("dmps", {})
        from lfd_fsa.sequencing import MIN_EXEMPLAR_LENGTH

        missing = [exemplar_key(s) for s in segmentation.segments()
                   if s.length >= MIN_EXEMPLAR_LENGTH and exemplar_key(s) not in dmps]
        if missing:
            raise DataError(f"dmps.json lacks the DMPs of segments {missing[:3]}{'...' if len(missing) > 3 else ''}: the model files do not match")
        return cls(
            task_name=manifest.get("task_name", ""), demonstrations=demos, segmentation=segmentation,
            frame_decisions=frames, dmps=dmps, fsa_basic=Fsa.load(str(root / files["fsa_basic"])),
            fsa_split=Fsa.load(str(root / files["fsa"])), seed=int(manifest.get("seed", 0)),
            config=manifest.get("config", {}), pictures=manifest.get("pictures", {}),
        )


def _write_json(path: pathlib.Path, data: Any) -> None:
    from lfd_data.atomic import write_json

    write_json(path, data, indent=1)


def _read_json(path: pathlib.Path, what: str) -> Any:
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise DataError(f"{path} is missing ({what})") from None
    except json.JSONDecodeError as exc:
        raise DataError(f"{path} is not valid JSON ({what}): {exc}") from exc
