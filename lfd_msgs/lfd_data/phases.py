"""The scripted teacher's own phases of a recorded demonstration: ground truth for scoring only.

A bag recorded from the simulated PR2's scripted teacher (``lfd record``, thesis Ch. 4.5.1: "we used
hand-coded controllers to provide task demonstrations") keeps, beside its messages, the teacher's
step timeline in a sidecar file ``teacher_phases.yaml`` in the bag folder. The bag's messages are
what a real recorder of a real robot produces; the sidecar is what the teacher *meant* to do, so
a segmentation of the robot's data can be scored against it (the thesis' normalised Hamming
distance of its synthetic experiments, Ch. 4.5, :mod:`lfd_segmentation.metrics`). Nothing in
learning reads it.

File (YAML)::

    format: lfd.teacher_phases
    version: 1
    demo_id: pp_01
    task_name: pick_and_place
    variant: ''
    teacher_seed: 1
    arm: left                    # the arm the teacher moved
    source: ...                  # how the timeline was obtained (recorded, or regenerated and aligned)
    alignment: {...}             # optional: how well the timeline matches the recorded motion
    phases:                      # the teacher's steps, seconds from the demonstration's first step
      - {name: reach_red, start: 0.52, end: 3.10}
      - ...

Steps overlap where the teacher blends one move into the next (via-point blending): a time step
in an overlap belongs to the earlier step before the overlap's midpoint and to the later one
after it. Time steps before the first step or after the last are ``"rest"`` (the arm is still).
A step's *skill* is its name without a trailing ``_<number>`` (the teacher's ``return_home_1`` and
``return_home_2`` are the same skill, thesis Fig. 4.4's "return").
"""
from __future__ import annotations

import pathlib
import re
from dataclasses import dataclass, field

import numpy as np

from lfd_data.model import ARM_NAMES, DataError, arm_index

PHASES_FILE = "teacher_phases.yaml"
PHASES_FORMAT = "lfd.teacher_phases"
PHASES_VERSION = 1
REST = "rest"
"""The label of time steps outside every teacher step (before the first one, after the last one)."""


def skill_of(step_name: str) -> str:
    """The skill a teacher step belongs to: its name without a trailing ``_<number>``."""
    return re.sub(r"_\d+$", "", str(step_name))


@dataclass
class TeacherPhases:
    """One demonstration's teacher steps ``(name, start_s, end_s)`` in demonstration time."""

    demo_id: str
    task_name: str
    arm: int
    phases: list[tuple[str, float, float]]
    variant: str = ""
    teacher_seed: int | None = None
    source: str = ""
    alignment: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.arm = arm_index(self.arm)
        self.phases = [(str(n), float(a), float(b)) for n, a, b in self.phases]
        where = f"teacher phases of {self.demo_id!r}"
        if not self.phases:
            raise DataError(f"{where}: no phases")
        for n, a, b in self.phases:
            if not (np.isfinite(a) and np.isfinite(b)) or b < a:
                raise DataError(f"{where}: phase {n!r} has start {a} and end {b}")
        starts = [a for _, a, _ in self.phases]
        if starts != sorted(starts):
            raise DataError(f"{where}: phases are not in time order")

    def boundaries(self) -> list[float]:
        """Cut times between consecutive phases (the midpoint of their overlap, else the later start)."""
        cuts = []
        for (_, _, end), (_, start, _) in zip(self.phases[:-1], self.phases[1:]):
            cuts.append(0.5 * (start + end) if start < end else start)
        return cuts

    def step_names(self, times) -> np.ndarray:
        """The teacher step (or ``"rest"``) of every time ``times`` (seconds, demonstration time)."""
        t = np.asarray(times, float).ravel()
        out = np.full(t.shape, REST, dtype=object)
        first, last = self.phases[0][1], max(b for _, _, b in self.phases)
        cuts = np.asarray(self.boundaries())
        k = np.searchsorted(cuts, t, side="right")
        inside = (t >= first - 1e-9) & (t <= last + 1e-9)
        names = np.array([n for n, _, _ in self.phases], dtype=object)
        out[inside] = names[k[inside]]
        return out

    def labels(self, times) -> np.ndarray:
        """The teacher's skill (``skill_of`` of its step, or ``"rest"``) at every time in ``times``."""
        return np.array([skill_of(n) for n in self.step_names(times)], dtype=object)

    def to_dict(self) -> dict:
        d = {"format": PHASES_FORMAT, "version": PHASES_VERSION, "demo_id": self.demo_id, "task_name": self.task_name,
             "variant": self.variant, "teacher_seed": self.teacher_seed, "arm": ARM_NAMES[self.arm],
             "source": self.source}
        if self.alignment:
            d["alignment"] = dict(self.alignment)
        d["phases"] = [{"name": n, "start": round(a, 4), "end": round(b, 4)} for n, a, b in self.phases]
        return d

    @classmethod
    def from_dict(cls, data: dict, source: str = "teacher phases") -> "TeacherPhases":
        if not isinstance(data, dict) or data.get("format") != PHASES_FORMAT:
            raise DataError(f"{source} is not a teacher-phases file (format "
                            f"{data.get('format') if isinstance(data, dict) else None!r}, expected {PHASES_FORMAT!r})")
        if int(data.get("version", 0)) > PHASES_VERSION:
            raise DataError(f"{source} has version {data['version']}, newer than supported ({PHASES_VERSION})")
        try:
            seed = data.get("teacher_seed")
            return cls(str(data["demo_id"]), str(data.get("task_name", "")), data.get("arm", 0),
                       [(p["name"], p["start"], p["end"]) for p in data["phases"]], str(data.get("variant") or ""),
                       None if seed is None else int(seed), str(data.get("source", "")), dict(data.get("alignment") or {}))
        except (KeyError, TypeError, ValueError) as exc:
            if isinstance(exc, DataError):
                raise
            raise DataError(f"{source} is malformed: {exc!r}") from exc


def phases_path(bag_dir) -> pathlib.Path:
    return pathlib.Path(bag_dir) / PHASES_FILE


def save_phases(bag_dir, phases: TeacherPhases) -> pathlib.Path:
    """Write ``teacher_phases.yaml`` into the bag folder (atomically: a temporary file renamed)."""
    import yaml

    from lfd_data.atomic import write_text

    path = phases_path(bag_dir)
    header = ("# The scripted teacher's steps in this demonstration (seconds from its first step), for scoring\n"
              "# a segmentation only (lfd_data.phases); learning never reads this file.\n")
    return write_text(path, header + yaml.safe_dump(phases.to_dict(), sort_keys=False, default_flow_style=None, width=120))


def load_phases(bag_dir) -> TeacherPhases | None:
    """The teacher phases beside a bag, or None when the bag has none (e.g. a human demonstration)."""
    import yaml

    path = phases_path(bag_dir)
    if not path.is_file():
        return None
    try:
        data = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise DataError(f"cannot read {path}: {exc}") from exc
    return TeacherPhases.from_dict(data, source=str(path))


def phases_from_steps(demo_id: str, task_name: str, arm, steps, offset_s: float, **kwargs) -> TeacherPhases:
    """TeacherPhases from the teacher's ``steps`` [(name, t_start, t_end)] (seconds from the start of
    its motion) shifted by ``offset_s`` (when that motion started, in demonstration time)."""
    return TeacherPhases(demo_id, task_name, arm, [(n, a + offset_s, b + offset_s) for n, a, b in steps], **kwargs)
