"""Skill library (thesis Ch. 4.5.2): learned motion categories saved, frozen and recognised later.

A library holds, per arm, the VAR parameters of each motion category (in that arm's
preprocessed units), the preprocessing itself (new data is normalised exactly as the library's
data was, so the frozen parameters apply unchanged), and how many training sequences used each
category. In a later run the library's categories enter the beta process as features already
owned by the library's sequences (``p(f_ik = 1) = (m_k + m_-ik) / (N_lib + N)``), keep their
parameters and ids, and new categories can still be born.

File: JSON, ``{"format": "lfd.skill_library", "version": 1, "arms": {...}}``; no pickle.
"""
from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np

from lfd_data import ARM_NAMES, DataError, Segmentation, arm_index
from lfd_segmentation.preprocess import Preprocessing
from lfd_segmentation.sampler import FrozenModes

LIBRARY_FORMAT = "lfd.skill_library"
LIBRARY_VERSION = 1


@dataclass
class ArmLibrary:
    arm: int
    dimension: int
    ar_order: int
    affine: bool
    preprocessing: Preprocessing
    labels: list
    A: np.ndarray        # (k, d, m)
    Sigma: np.ndarray    # (k, d, d)
    counts: np.ndarray   # (k,)
    n_objects: int

    def frozen(self) -> FrozenModes:
        return FrozenModes(list(self.labels), self.A.copy(), self.Sigma.copy(), self.counts.copy(), int(self.n_objects))

    def to_dict(self) -> dict:
        return {"dimension": self.dimension, "ar_order": self.ar_order, "affine": self.affine,
                "preprocessing": self.preprocessing.to_dict(), "num_objects": int(self.n_objects),
                "modes": [{"label": int(l), "A": a.tolist(), "Sigma": s.tolist(), "num_sequences": int(c)}
                          for l, a, s, c in zip(self.labels, self.A, self.Sigma, self.counts)]}

    @classmethod
    def from_model(cls, arm: int, m: dict) -> "ArmLibrary":
        modes = m["modes"]
        d = int(m["dimension"])
        r, aff = int(m["ar_order"]), bool(m["affine"])
        mm = d * r + (1 if aff else 0)
        A = np.asarray([x["A"] for x in modes], float).reshape(len(modes), d, mm)
        S = np.asarray([x["Sigma"] for x in modes], float).reshape(len(modes), d, d)
        if not np.all(np.isfinite(A)) or not np.all(np.isfinite(S)):
            raise DataError("skill library has non-finite parameters")
        try:
            np.linalg.cholesky(S)
        except np.linalg.LinAlgError:
            raise DataError("skill library has a covariance that is not positive definite") from None
        return cls(arm, d, r, aff, Preprocessing.from_dict(m["preprocessing"]), [int(x["label"]) for x in modes], A, S,
                   np.asarray([max(1, int(x.get("num_sequences", 1))) for x in modes], np.int64),
                   int(m.get("num_objects", max(1, len(modes)))))


class SkillLibrary:
    """Frozen motion categories per arm; build with :meth:`from_segmentation`, :meth:`load`."""

    def __init__(self, arms: dict[int, ArmLibrary] | None = None) -> None:
        self.arms: dict[int, ArmLibrary] = dict(arms or {})

    def arm_entry(self, arm: int) -> ArmLibrary | None:
        return self.arms.get(arm_index(arm))

    def labels(self) -> list[int]:
        return sorted(l for a in self.arms.values() for l in a.labels)

    def next_label(self) -> int:
        labs = self.labels()
        return (max(labs) + 1) if labs else 0

    @classmethod
    def from_segmentation(cls, seg: Segmentation) -> "SkillLibrary":
        """The kept chain's modes of every arm of a segmentation made by this package."""
        arms = {}
        for m in (seg.model or {}).get("arms", []):
            arm = arm_index(m["arm"])
            arms[arm] = ArmLibrary.from_model(arm, m)
        if not arms:
            raise DataError("the segmentation holds no BP-AR-HMM model to build a library from")
        return cls(arms)

    @classmethod
    def from_labelled(cls, demos, segmentation: Segmentation, config=None) -> "SkillLibrary":
        """A library from pre-segmented demonstrations (thesis Ch. 4.5.2: "we simulate a previously
        existing library of skills by providing the robot with a pre-segmented demonstration"):
        each motion category of ``segmentation`` (labels of these ``demos``, per arm) becomes a
        frozen mode whose VAR parameters are the MNIW posterior mean given the steps it labels
        (A = M_n, Sigma = S_n / (nu_n - d - 1)), in the units of these demonstrations'
        preprocessing (``config``: its prior and VAR order; default ``SegmentationConfig()``)."""
        from lfd_segmentation import mniw
        from lfd_segmentation.config import SegmentationConfig
        from lfd_segmentation.core import arm_chunks, prepare
        from lfd_segmentation.sampler import make_prior

        cfg = config or SegmentationConfig()
        by_id = {d.demo_id: d for d in demos}
        arms = {}
        for arm in sorted({int(dl.arm) for dl in segmentation.demos}):
            entries = [dl for dl in segmentation.demos if int(dl.arm) == arm]
            missing = [dl.demo_id for dl in entries if dl.demo_id not in by_id]
            if missing:
                raise DataError(f"the segmentation names demonstrations that are not given: {missing}")
            members = [(by_id[dl.demo_id], dl, *arm_chunks(by_id[dl.demo_id], arm)) for dl in entries]
            members = [m for m in members if m[2]]
            problem = prepare([m[2] for m in members], [m[0].demo_id for m in members], cfg, arm=arm, min_steps=1)
            r, d = cfg.ar_order, problem.d
            rows, labs = [], []
            for si, seq in enumerate(problem.seqs):
                _, dl, _, idx = members[problem.seq_index[si]]
                if len(dl.labels) != by_id[dl.demo_id].num_steps:
                    raise DataError(f"the segmentation of {dl.demo_id!r} has {len(dl.labels)} labels for "
                                    f"{by_id[dl.demo_id].num_steps} steps")
                modelled = np.concatenate([np.asarray(i)[r:] for i in idx if len(i) > r])
                rows.append(seq.Zxy)
                labs.append(np.asarray(dl.labels)[modelled])
            Z, lab = np.vstack(rows), np.concatenate(labs)
            keep = lab >= 0
            cats = sorted(int(k) for k in np.unique(lab[keep]))
            S = np.stack([Z[lab == k].T @ Z[lab == k] for k in cats])
            n = np.array([int(np.sum(lab == k)) for k in cats])
            m = Z.shape[1] - d
            prior = make_prior(d, m, cfg, problem.S0_diag)
            Mn, _, nu_n, Sn = mniw.posterior(prior, S, n)
            Sigma = Sn / (nu_n - d - 1.0)[:, None, None]
            counts = np.array([sum(1 for x in labs if np.any(x == k)) for k in cats], np.int64)
            arms[arm] = ArmLibrary(arm, d, r, cfg.affine, problem.preprocessing, cats, Mn, Sigma, counts, len(problem.seqs))
        if not arms:
            raise DataError("the segmentation labels no demonstration steps to build a library from")
        return cls(arms)

    @classmethod
    def from_fit(cls, fit_result, arm: int = 0) -> "SkillLibrary":
        return cls({arm: ArmLibrary.from_model(arm, fit_result.model)})

    def merged_with(self, older: "SkillLibrary | None") -> "SkillLibrary":
        """This library plus the modes of ``older`` it lacks (modes of a library the new run was
        given but did not use), so re-saving after a recognition run loses no skill."""
        if older is None:
            return self
        arms = dict(self.arms)
        for arm, old in older.arms.items():
            new = arms.get(arm)
            if new is None:
                arms[arm] = old
                continue
            missing = [i for i, l in enumerate(old.labels) if l not in new.labels]
            if missing:
                arms[arm] = ArmLibrary(arm, new.dimension, new.ar_order, new.affine, new.preprocessing,
                                       list(new.labels) + [old.labels[i] for i in missing],
                                       np.concatenate([new.A, old.A[missing]]), np.concatenate([new.Sigma, old.Sigma[missing]]),
                                       np.concatenate([new.counts, old.counts[missing]]), new.n_objects)
        return SkillLibrary(arms)

    def to_dict(self) -> dict:
        return {"format": LIBRARY_FORMAT, "version": LIBRARY_VERSION,
                "arms": {ARM_NAMES[a]: e.to_dict() for a, e in sorted(self.arms.items())}}

    def save(self, path: str) -> None:
        from lfd_data.atomic import write_json

        write_json(path, self.to_dict(), indent=1)  # atomic (lfd_data.atomic)

    @classmethod
    def from_dict(cls, data: dict, source: str = "skill library") -> "SkillLibrary":
        if not isinstance(data, dict) or data.get("format") != LIBRARY_FORMAT:
            raise DataError(f"{source} is not a skill library (format {data.get('format') if isinstance(data, dict) else None!r})")
        if int(data.get("version", 0)) > LIBRARY_VERSION:
            raise DataError(f"{source} has version {data['version']}, newer than supported ({LIBRARY_VERSION})")
        try:
            return cls({arm_index(name): ArmLibrary.from_model(arm_index(name), m) for name, m in data["arms"].items()})
        except (KeyError, TypeError, ValueError) as exc:
            if isinstance(exc, DataError):
                raise
            raise DataError(f"{source} is malformed: {exc!r}") from exc

    @classmethod
    def load(cls, path: str) -> "SkillLibrary":
        try:
            with open(path) as f:
                data = json.load(f)
        except OSError as exc:
            raise DataError(f"cannot read skill library {path}: {exc}") from exc
        except json.JSONDecodeError as exc:
            raise DataError(f"skill library {path} is not valid JSON: {exc}") from exc
        return cls.from_dict(data, source=f"skill library {path}")
