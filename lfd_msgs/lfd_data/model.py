"""The demonstration data model (thesis Ch. 4.4.1, 5.3.1), in plain NumPy.

A demonstration ``(X_i, O_i)`` holds, per time step, both arms' end-effector poses and gripper
openings (``x_t in SE(3) x SE(3) x R^2``), joint positions, the active arm, and the last observed
pose of each task object (``o_{i,j,t} in SE(3)``). Poses are ``(x, y, z, qx, qy, qz, qw)`` in
the robot torso frame (see :mod:`lfd_data.geometry`).

Segmentation results (motion-category labels per step, segments) and their JSON form live here
too, so every package reads and writes the same thing.
"""
from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field
from typing import Any, Iterable, Sequence

import numpy as np

from lfd_data.geometry import quat_canonical

ARM_LEFT = 0
ARM_RIGHT = 1
ARM_NAMES = ("left", "right")
SEGMENTATION_FORMAT = "lfd.segmentation"
SEGMENTATION_VERSION = 1
FRAME_TORSO = "torso"
FRAME_NONE = "none"
FRAME_GRIPPER = "gripper"
FRAME_WORLD = "world"
STATE_DIMENSION_NAMES = ("x", "y", "z", "qx", "qy", "qz", "qw", "gripper")
#: The fewest steps a demonstration must have to be segmented (the BP-AR-HMM of lfd_segmentation
#: refuses shorter ones; ``lfd bag check`` reports them): with fewer, the autoregressive model of
#: order r (1, 2) has hardly a step to fit and no segment boundary can be placed.
SEGMENTATION_MIN_STEPS = 5


class DataError(ValueError):
    """Malformed input data; the message names the demonstration (or file) at fault."""


def arm_index(arm: int | str) -> int:
    """0/1 or 'left'/'right' (also 'l'/'r') -> ARM_LEFT/ARM_RIGHT."""
    if isinstance(arm, str):
        a = arm.strip().lower()
        if a in ("left", "l"):
            return ARM_LEFT
        if a in ("right", "r"):
            return ARM_RIGHT
        raise DataError(f"unknown arm {arm!r} (expected 'left' or 'right')")
    if int(arm) not in (ARM_LEFT, ARM_RIGHT):
        raise DataError(f"unknown arm {arm!r} (expected 0=left or 1=right)")
    return int(arm)


@dataclass(frozen=True)
class ArmSwitch:
    """The active arm changes at ``step_index`` (thesis Ch. 5.3.1: a forced segment break)."""

    step_index: int
    from_arm: int
    to_arm: int


@dataclass
class Observation:
    """One observation of the robot and the task objects (a demonstration step, or live)."""

    left_pose: np.ndarray
    right_pose: np.ndarray
    left_gripper: float
    right_gripper: float
    object_ids: list[str]
    object_poses: np.ndarray  # (n, 7)
    active_arm: int = ARM_LEFT
    joint_names: list[str] = field(default_factory=list)
    joint_positions: np.ndarray = field(default_factory=lambda: np.zeros(0))
    stamp: float = 0.0

    def ee_pose(self, arm: int) -> np.ndarray:
        return self.left_pose if arm_index(arm) == ARM_LEFT else self.right_pose

    def gripper(self, arm: int) -> float:
        return self.left_gripper if arm_index(arm) == ARM_LEFT else self.right_gripper

    def object_pose(self, object_id: str) -> np.ndarray:
        try:
            return self.object_poses[self.object_ids.index(object_id)]
        except ValueError:
            raise DataError(f"unknown object {object_id!r}; known: {self.object_ids}") from None

    def feature_vector(self, object_ids: Sequence[str] | None = None) -> np.ndarray:
        """``y in SE(3)_1 x ... x SE(3)_{n+2} x R^2`` (thesis Ch. 5.3.2) as a flat vector.

        Order: left pose, right pose, left gripper, right gripper, then each object's pose in
        ``object_ids`` order. Quaternions take their w >= 0 representative so that q and -q
        (the same orientation) give the same features.
        """
        ids = list(self.object_ids if object_ids is None else object_ids)
        parts = [_pose_feature(self.left_pose), _pose_feature(self.right_pose), [self.left_gripper, self.right_gripper]]
        parts += [_pose_feature(self.object_pose(i)) for i in ids]
        return np.concatenate([np.asarray(p, float) for p in parts])


def _pose_feature(pose: np.ndarray) -> np.ndarray:
    pose = np.asarray(pose, float)
    return np.concatenate([pose[:3], quat_canonical(pose[3:])])


@dataclass
class Demonstration:
    """A whole, unsegmented demonstration (thesis Ch. 5.3.1), sampled at ``rate_hz``.

    Arrays are indexed by step t = 0..T-1. ``times`` are seconds since ``start_time``.
    """

    demo_id: str
    task_name: str
    times: np.ndarray                 # (T,)
    left_pose: np.ndarray             # (T, 7)
    right_pose: np.ndarray            # (T, 7)
    left_gripper: np.ndarray          # (T,)
    right_gripper: np.ndarray         # (T,)
    active_arm: np.ndarray            # (T,) ARM_LEFT / ARM_RIGHT
    object_ids: list[str]
    object_poses: np.ndarray          # (T, n, 7)
    joint_names: list[str] = field(default_factory=list)
    joint_positions: np.ndarray | None = None  # (T, J); None -> zeros (T, 0)
    marker_ids: list[int] = field(default_factory=list)
    arm_switches: list[ArmSwitch] | None = None  # None -> derived from active_arm
    rate_hz: float = 10.0
    start_ns: int = 0                 # absolute time of step 0 (ns; sim or wall clock)
    source_bag: str = ""
    is_correction: bool = False
    frame_id: str = FRAME_TORSO

    def __post_init__(self) -> None:
        T = len(np.asarray(self.times))
        # Times are kept on the nanosecond grid that message stamps carry, so conversions are exact.
        self.times = np.round(np.asarray(self.times, dtype=float) * 1e9) / 1e9
        self.start_ns = int(self.start_ns)
        self.left_pose = np.asarray(self.left_pose, dtype=float).reshape(T, 7)
        self.right_pose = np.asarray(self.right_pose, dtype=float).reshape(T, 7)
        self.left_gripper = np.asarray(self.left_gripper, dtype=float).reshape(T)
        self.right_gripper = np.asarray(self.right_gripper, dtype=float).reshape(T)
        self.active_arm = np.asarray(self.active_arm, dtype=np.int64).reshape(T)
        self.object_ids = [str(o) for o in self.object_ids]
        self.object_poses = np.asarray(self.object_poses, dtype=float).reshape(T, len(self.object_ids), 7)
        self.joint_names = [str(j) for j in self.joint_names]
        if self.joint_positions is None:
            self.joint_positions = np.zeros((T, len(self.joint_names)))
        self.joint_positions = np.asarray(self.joint_positions, dtype=float).reshape(T, len(self.joint_names))
        if not self.marker_ids:
            self.marker_ids = [-1] * len(self.object_ids)
        self.marker_ids = [int(m) for m in self.marker_ids]
        if self.arm_switches is None:
            self.arm_switches = arm_switches_from_active(self.active_arm)
        self.arm_switches = [ArmSwitch(int(s.step_index), int(s.from_arm), int(s.to_arm)) for s in self.arm_switches]

    # -- shape ------------------------------------------------------------------------------
    @property
    def num_steps(self) -> int:
        return int(self.times.shape[0])

    @property
    def duration(self) -> float:
        return float(self.times[-1] - self.times[0]) if self.num_steps else 0.0

    # -- per-arm views ----------------------------------------------------------------------
    def ee_pose(self, arm: int | str) -> np.ndarray:
        return self.left_pose if arm_index(arm) == ARM_LEFT else self.right_pose

    def gripper(self, arm: int | str) -> np.ndarray:
        return self.left_gripper if arm_index(arm) == ARM_LEFT else self.right_gripper

    def arm_state(self, arm: int | str) -> np.ndarray:
        """(T, 8) position, quaternion and gripper of one arm: the data the thesis segments (Fig. 4.4)."""
        return np.concatenate([self.ee_pose(arm), self.gripper(arm)[:, None]], axis=1)

    def active_runs(self, arm: int | str) -> list[tuple[int, int]]:
        """Maximal [start, end] (inclusive) step ranges in which ``arm`` is the active arm."""
        a = arm_index(arm)
        mask = self.active_arm == a
        runs, t = [], 0
        while t < self.num_steps:
            if mask[t]:
                s = t
                while t + 1 < self.num_steps and mask[t + 1]:
                    t += 1
                runs.append((s, t))
            t += 1
        return runs

    def object_pose(self, object_id: str, t: int) -> np.ndarray:
        try:
            return self.object_poses[t, self.object_ids.index(object_id)]
        except ValueError:
            raise DataError(f"demonstration {self.demo_id!r} has no object {object_id!r}; objects: {self.object_ids}") from None

    def observation(self, t: int) -> Observation:
        t = int(t)
        return Observation(
            left_pose=self.left_pose[t].copy(),
            right_pose=self.right_pose[t].copy(),
            left_gripper=float(self.left_gripper[t]),
            right_gripper=float(self.right_gripper[t]),
            object_ids=list(self.object_ids),
            object_poses=self.object_poses[t].copy(),
            active_arm=int(self.active_arm[t]),
            joint_names=list(self.joint_names),
            joint_positions=self.joint_positions[t].copy(),
            stamp=self.start_ns * 1e-9 + float(self.times[t]),
        )

    # -- checks -----------------------------------------------------------------------------
    def validate(self, min_steps: int = 2) -> "Demonstration":
        """Raise :class:`DataError` naming this demonstration if anything is malformed."""
        name = f"demonstration {self.demo_id!r}"
        if not self.demo_id:
            raise DataError("a demonstration has an empty demo_id")
        T = self.num_steps
        if T < min_steps:
            raise DataError(f"{name} has {T} steps; at least {min_steps} are needed")
        if not np.all(np.diff(self.times) > 0):
            raise DataError(f"{name}: times are not strictly increasing")
        for label, arr in (("times", self.times), ("left_pose", self.left_pose), ("right_pose", self.right_pose),
                           ("left_gripper", self.left_gripper), ("right_gripper", self.right_gripper),
                           ("object_poses", self.object_poses), ("joint_positions", self.joint_positions)):
            if not np.all(np.isfinite(arr)):
                bad = np.argwhere(~np.isfinite(np.asarray(arr).reshape(T, -1)))[0][0] if arr.size else 0
                raise DataError(f"{name}: {label} has NaN or inf (first at step {bad})")
        for label, arr in (("left_pose", self.left_pose), ("right_pose", self.right_pose)):
            n = np.linalg.norm(arr[:, 3:], axis=1)
            if np.any(np.abs(n - 1.0) > 1e-3):
                raise DataError(f"{name}: {label} has non-unit quaternions (norm {n[np.argmax(np.abs(n - 1))]:.4f})")
        if np.any((self.active_arm != ARM_LEFT) & (self.active_arm != ARM_RIGHT)):
            raise DataError(f"{name}: active_arm must be 0 (left) or 1 (right)")
        if len(set(self.object_ids)) != len(self.object_ids):
            raise DataError(f"{name}: duplicate object ids {self.object_ids}")
        if len(self.marker_ids) != len(self.object_ids):
            raise DataError(f"{name}: {len(self.marker_ids)} marker ids for {len(self.object_ids)} objects")
        if self.arm_switches != arm_switches_from_active(self.active_arm):
            raise DataError(f"{name}: arm_switches do not match the active_arm sequence")
        return self

    def equals(self, other: "Demonstration") -> bool:
        """Exact equality of every field (arrays compared bit for bit)."""
        if not isinstance(other, Demonstration):
            return False
        for f in dataclasses.fields(self):
            a, b = getattr(self, f.name), getattr(other, f.name)
            if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
                if not (np.shape(a) == np.shape(b) and np.array_equal(a, b)):
                    return False
            elif a != b:
                return False
        return True


def arm_switches_from_active(active_arm: np.ndarray) -> list[ArmSwitch]:
    a = np.asarray(active_arm).astype(int)
    idx = np.flatnonzero(a[1:] != a[:-1]) + 1
    return [ArmSwitch(int(i), int(a[i - 1]), int(a[i])) for i in idx]


# ---------------------------------------------------------------------------------------------
# Segmentation
# ---------------------------------------------------------------------------------------------

@dataclass
class Segment:
    """Steps ``start..end`` (inclusive) of one demonstration and arm, in one motion category."""

    demo_id: str
    arm: int
    start: int
    end: int
    label: int
    coordinate_frame: str = ""

    @property
    def length(self) -> int:
        return self.end - self.start + 1


def segments_from_labels(labels: Sequence[int], demo_id: str = "", arm: int = ARM_LEFT,
                         breaks: Iterable[int] = ()) -> list[Segment]:
    """Maximal runs of equal labels; a run is also cut where a step index is in ``breaks``.

    Steps labelled -1 (arm inactive) belong to no segment.
    """
    labels = np.asarray(labels, dtype=np.int64)
    cut = set(int(b) for b in breaks)
    out: list[Segment] = []
    start = 0
    for t in range(1, len(labels) + 1):
        if t == len(labels) or labels[t] != labels[t - 1] or t in cut:
            if labels[start] >= 0:
                out.append(Segment(demo_id, arm, start, t - 1, int(labels[start])))
            start = t
    return out


@dataclass
class DemoLabels:
    """Motion-category labels of one demonstration and arm, and its segments."""

    demo_id: str
    arm: int
    labels: np.ndarray
    segments: list[Segment]

    def __post_init__(self) -> None:
        self.labels = np.asarray(self.labels, dtype=np.int64)


@dataclass
class ChainSummary:
    chain: int
    seed: int
    iterations: int
    log_likelihood: float
    num_motion_categories: int
    log_likelihood_trace: list[float] = field(default_factory=list)


@dataclass
class Segmentation:
    """A BP-AR-HMM segmentation of a set of demonstrations (thesis Ch. 4.4.2, 5.3.1).

    ``model`` is the JSON-able state of the kept chain (motion-category parameters,
    preprocessing, hyperparameters) as written by lfd_segmentation.
    """

    demos: list[DemoLabels]
    num_motion_categories: int
    log_likelihood: float
    seed: int
    best_chain: int = 0
    chains: list[ChainSummary] = field(default_factory=list)
    model: dict = field(default_factory=dict)

    def segments(self, arm: int | None = None) -> list[Segment]:
        return [s for d in self.demos if arm is None or d.arm == arm for s in d.segments]

    def for_demo(self, demo_id: str, arm: int) -> DemoLabels:
        for d in self.demos:
            if d.demo_id == demo_id and d.arm == arm:
                return d
        raise DataError(f"segmentation has no entry for demonstration {demo_id!r}, arm {ARM_NAMES[arm]}")

    def check_matches(self, demonstrations: Sequence[Demonstration]) -> None:
        """Raise DataError if this segmentation does not fit ``demonstrations`` (ids, lengths, indices)."""
        by_id = {d.demo_id: d for d in demonstrations}
        if not demonstrations:
            raise DataError("no demonstrations given")
        for d in self.demos:
            if d.demo_id not in by_id:
                raise DataError(f"segmentation names demonstration {d.demo_id!r}, which is not among {sorted(by_id)}")
            T = by_id[d.demo_id].num_steps
            if len(d.labels) != T:
                raise DataError(f"segmentation of {d.demo_id!r} has {len(d.labels)} labels for {T} steps")
            for s in d.segments:
                if not (0 <= s.start <= s.end < T):
                    raise DataError(f"segment {s.start}-{s.end} of {d.demo_id!r} is outside its {T} steps")

    # -- JSON -------------------------------------------------------------------------------
    def to_json_dict(self) -> dict[str, Any]:
        return {
            "format": SEGMENTATION_FORMAT,
            "version": SEGMENTATION_VERSION,
            "demos": [
                {
                    "name": d.demo_id,
                    "arm": ARM_NAMES[d.arm],
                    "labels": [int(x) for x in d.labels],
                    "segments": [
                        {"start": s.start, "end": s.end, "label": s.label, "frame": s.coordinate_frame}
                        for s in d.segments
                    ],
                }
                for d in self.demos
            ],
            "num_modes": int(self.num_motion_categories),
            "log_likelihood": _json_float(self.log_likelihood),
            "seed": int(self.seed),
            "best_chain": int(self.best_chain),
            "chains": [
                {
                    "chain": c.chain,
                    "seed": int(c.seed),
                    "iterations": c.iterations,
                    "log_likelihood": _json_float(c.log_likelihood),
                    "num_modes": c.num_motion_categories,
                    "trace": [_json_float(x) for x in c.log_likelihood_trace],
                }
                for c in self.chains
            ],
            "model": self.model,
        }

    @classmethod
    def from_json_dict(cls, data: dict[str, Any]) -> "Segmentation":
        if data.get("format", SEGMENTATION_FORMAT) != SEGMENTATION_FORMAT:
            raise DataError(f"not a segmentation file (format {data.get('format')!r})")
        if int(data.get("version", 1)) > SEGMENTATION_VERSION:
            raise DataError(f"segmentation file version {data['version']} is newer than supported ({SEGMENTATION_VERSION})")
        try:
            demos = []
            for d in data["demos"]:
                arm = arm_index(d.get("arm", "left"))
                segs = [Segment(d["name"], arm, int(s["start"]), int(s["end"]), int(s["label"]), s.get("frame", ""))
                        for s in d["segments"]]
                demos.append(DemoLabels(d["name"], arm, np.asarray(d["labels"], dtype=np.int64), segs))
            chains = [ChainSummary(int(c.get("chain", i)), int(c["seed"]), int(c.get("iterations", 0)),
                                   float(c["log_likelihood"]), int(c.get("num_modes", 0)), [float(x) for x in c.get("trace", [])])
                      for i, c in enumerate(data.get("chains", []))]
            return cls(demos, int(data["num_modes"]), float(data["log_likelihood"]), int(data["seed"]),
                       int(data.get("best_chain", 0)), chains, data.get("model", {}))
        except (KeyError, TypeError, ValueError) as exc:
            raise DataError(f"malformed segmentation JSON: {exc}") from exc

    def to_json(self, indent: int | None = 1) -> str:
        return json.dumps(self.to_json_dict(), indent=indent)

    @classmethod
    def from_json(cls, text: str) -> "Segmentation":
        try:
            return cls.from_json_dict(json.loads(text))
        except json.JSONDecodeError as exc:
            raise DataError(f"segmentation file is not valid JSON: {exc}") from exc

    def save(self, path: str) -> None:
        """Write the JSON file atomically (lfd_data.atomic: a failure leaves an old file intact)."""
        from lfd_data.atomic import write_text

        write_text(path, self.to_json())

    @classmethod
    def load(cls, path: str) -> "Segmentation":
        try:
            with open(path) as f:
                return cls.from_json(f.read())
        except OSError as exc:
            raise DataError(f"cannot read segmentation {path}: {exc}") from exc


def _json_float(x: float) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None
