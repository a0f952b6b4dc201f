"""Pure core of the demo recorder: raw logs -> one :class:`lfd_data.Demonstration` (thesis Ch. 5.3.1).

The recorder node appends the raw messages it receives to three logs (joint states, fiducial
object poses, active-arm events); on stop, :func:`build_demonstration` turns them into the
demonstration the learning pipeline uses:

1. a uniform time grid at ``rate_hz`` (10 Hz in the thesis) from the start to the end of the
   recording;
2. joint positions linearly interpolated onto the grid (each joint separately);
3. both end-effector poses by forward kinematics of the interpolated arm joints (torso frame),
   and both gripper openings from the gripper joints;
4. smoothing of the 10 Hz series (:func:`smooth_series`, :func:`smooth_quaternions`):

   - ``"savgol"`` (default): Savitzky-Golay, window 5 samples (0.5 s), polynomial order 2,
     ``mode="interp"`` at the ends (a local quadratic fit, so a constant or linear or quadratic
     motion passes unchanged);
   - ``"moving_average"``: centred moving average over 3 samples, the window shrinking
     symmetrically at the ends (end points are kept);
   - ``"none"``.

   Positions and gripper openings are filtered per coordinate. Quaternions are first made
   sign-continuous along the series (q and -q are the same orientation), filtered per component
   with the same filter, re-normalised, and made sign-continuous again;
5. per step, the last observed pose of every task object (the most recent fiducial detection at
   or before that step; before the first detection inside the recording, the latest one seen
   before the recording started);
6. the active arm per step (a step function of the active-arm events, starting from the arm
   given at start), from which the arm switches follow (:func:`lfd_data.model.arm_switches_from_active`).

No ROS imports here: the node shell converts messages to the plain logs below.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np
from scipy.signal import savgol_filter

from lfd_data.geometry import quat_make_continuous, quat_normalize
from lfd_data.model import ARM_LEFT, ARM_RIGHT, DataError, Demonstration, FRAME_TORSO, arm_index

SMOOTHING_METHODS = ("savgol", "moving_average", "none")
SAVGOL_WINDOW = 5
SAVGOL_ORDER = 2
MOVING_AVERAGE_WINDOW = 3


# -- raw logs ---------------------------------------------------------------------------------
@dataclass
class JointLog:
    """Joint states as received: ``times_ns`` (N,), a fixed list of names, positions (N, J)."""

    names: list[str] = field(default_factory=list)
    times_ns: list[int] = field(default_factory=list)
    positions: list[np.ndarray] = field(default_factory=list)

    def append(self, t_ns: int, names: Sequence[str], positions: Sequence[float]) -> None:
        """Add one joint state; joints are matched by name (their order may change)."""
        names = list(names)
        pos = np.asarray(positions, dtype=float)
        if len(names) != len(pos):
            raise DataError(f"joint state has {len(names)} names and {len(pos)} positions")
        if not self.names:
            self.names = names
        if names == self.names:
            row = pos
        else:
            index = {n: i for i, n in enumerate(names)}
            missing = [n for n in self.names if n not in index]
            if missing:
                raise DataError(f"joint state lacks joints {missing[:5]}")
            row = pos[[index[n] for n in self.names]]
        self.times_ns.append(int(t_ns))
        self.positions.append(row)

    def __len__(self) -> int:
        return len(self.times_ns)

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        t = np.asarray(self.times_ns, dtype=np.int64)
        q = np.asarray(self.positions, dtype=float).reshape(len(t), len(self.names))
        order = np.argsort(t, kind="stable")
        return t[order], q[order]


@dataclass
class FiducialLog:
    """Object pose observations ``(t_ns, object_id, marker_id, pose (7,))`` as they arrive."""

    entries: list[tuple[int, str, int, np.ndarray]] = field(default_factory=list)

    def append(self, t_ns: int, object_id: str, marker_id: int, pose: Sequence[float]) -> None:
        p = np.asarray(pose, dtype=float).reshape(7)
        if not np.all(np.isfinite(p)):
            return  # a detection with NaN is no observation
        self.entries.append((int(t_ns), str(object_id), int(marker_id), p))

    def seen(self) -> set[str]:
        return {e[1] for e in self.entries}

    def marker_id(self, object_id: str) -> int:
        for _, oid, mid, _ in reversed(self.entries):
            if oid == object_id:
                return mid
        return -1

    def object_ids(self) -> list[str]:
        """Objects in order of first observation."""
        out: list[str] = []
        for _, oid, _, _ in self.entries:
            if oid not in out:
                out.append(oid)
        return out


@dataclass
class ArmLog:
    """Active-arm events ``(t_ns, arm)`` (the teacher's joystick button on the real PR2)."""

    events: list[tuple[int, int]] = field(default_factory=list)

    def append(self, t_ns: int, arm: int) -> None:
        self.events.append((int(t_ns), arm_index(int(arm))))


# -- the robot facts the recorder needs -------------------------------------------------------
@dataclass
class RecorderKinematics:
    """What the recorder needs to know about the robot.

    ``arm_joint_names[arm]``: the 7 joints FK takes, in order; ``fk(arm, q7) -> pose (7,)`` in
    the torso frame; ``gripper_joint_names[arm]``: the joint whose position gives the gripper
    opening via ``gripper_opening(arm, position) -> metres``.
    """

    arm_joint_names: Sequence[Sequence[str]]
    fk: Callable[[int, np.ndarray], np.ndarray]
    gripper_joint_names: Sequence[str]
    gripper_opening: Callable[[int, float], float] = lambda arm, position: float(position)
    fk_batched: bool = False   # fk(arm, q (N, 7)) -> (N, 7) in one call


GRIPPER_JOINTS = ("l_gripper_joint", "r_gripper_joint")


def pr2_recorder_kinematics() -> RecorderKinematics:
    """The simulated (and real) PR2: Pinocchio FK of :mod:`lfd_sim_bridge.kinematics`.

    The gripper opening is the ``l_gripper_joint`` / ``r_gripper_joint`` position in metres,
    as the real PR2 reports it in ``/joint_states`` (and as the sim bridge publishes it).
    """
    from lfd_sim_bridge.kinematics import Pr2Kinematics

    kin = Pr2Kinematics()
    return RecorderKinematics([kin.arm_joint_names(ARM_LEFT), kin.arm_joint_names(ARM_RIGHT)],
                              kin.fk, list(GRIPPER_JOINTS), fk_batched=True)


# -- steps of the pipeline --------------------------------------------------------------------
def time_grid(start_ns: int, end_ns: int, rate_hz: float) -> np.ndarray:
    """Grid ``start_ns + k / rate_hz`` (integer ns) for every k with the time <= ``end_ns``."""
    if rate_hz <= 0 or not np.isfinite(rate_hz):
        raise DataError(f"rate_hz must be positive, got {rate_hz}")
    if end_ns < start_ns:
        raise DataError("the recording ends before it starts")
    n = int(np.floor((end_ns - start_ns) * 1e-9 * rate_hz + 1e-9)) + 1
    return start_ns + np.round(np.arange(n) * (1e9 / rate_hz)).astype(np.int64)


def interpolate_joints(times_ns: np.ndarray, positions: np.ndarray, grid_ns: np.ndarray) -> np.ndarray:
    """Linear interpolation of each joint onto ``grid_ns`` (held constant beyond the data)."""
    t = (np.asarray(times_ns, dtype=np.int64) - grid_ns[0]).astype(float)
    g = (np.asarray(grid_ns, dtype=np.int64) - grid_ns[0]).astype(float)
    if len(t) == 0:
        raise DataError("no joint states were recorded")
    return np.stack([np.interp(g, t, positions[:, j]) for j in range(positions.shape[1])], axis=1) \
        if positions.shape[1] else np.zeros((len(g), 0))


def smooth_series(x: np.ndarray, method: str = "savgol") -> np.ndarray:
    """Smooth a (T, D) series along time with the recorder's filter (see the module docstring)."""
    x = np.asarray(x, dtype=float)
    if method not in SMOOTHING_METHODS:
        raise DataError(f"unknown smoothing {method!r}; expected one of {SMOOTHING_METHODS}")
    T = x.shape[0]
    if method == "none" or T < 3:
        return x.copy()
    if method == "savgol":
        window = min(SAVGOL_WINDOW, T if T % 2 == 1 else T - 1)
        if window <= SAVGOL_ORDER:
            return x.copy()
        return savgol_filter(x, window, SAVGOL_ORDER, axis=0, mode="interp")
    half = MOVING_AVERAGE_WINDOW // 2
    out = np.empty_like(x)
    for t in range(T):
        h = min(half, t, T - 1 - t)
        out[t] = x[t - h:t + h + 1].mean(axis=0)
    return out


def smooth_quaternions(q: np.ndarray, method: str = "savgol") -> np.ndarray:
    """Sign-continuous, per-component smoothing of a (T, 4) unit-quaternion series, re-normalised."""
    q = quat_make_continuous(quat_normalize(q))
    return quat_make_continuous(quat_normalize(smooth_series(q, method)))


def smooth_poses(poses: np.ndarray, method: str = "savgol") -> np.ndarray:
    poses = np.asarray(poses, dtype=float)
    return np.concatenate([smooth_series(poses[:, :3], method), smooth_quaternions(poses[:, 3:], method)], axis=1)


def last_observed_poses(log: FiducialLog, object_ids: Sequence[str], grid_ns: np.ndarray) -> np.ndarray:
    """(T, n, 7): per step, each object's most recent observed pose at or before that step.

    Steps before an object's first observation take its first observation (the recorder only
    starts once every object has been seen, so that pose is from before the start).
    """
    T = len(grid_ns)
    out = np.zeros((T, len(object_ids), 7))
    for k, oid in enumerate(object_ids):
        obs = sorted(((t, p) for t, o, _, p in log.entries if o == oid), key=lambda e: e[0])
        if not obs:
            raise DataError(f"object {oid!r} was never observed")
        ts = np.array([t for t, _ in obs], dtype=np.int64)
        ps = np.array([p for _, p in obs])
        idx = np.searchsorted(ts, grid_ns, side="right") - 1
        out[:, k] = ps[np.clip(idx, 0, len(obs) - 1)]
    return out


def active_arm_series(log: ArmLog, initial_arm: int, grid_ns: np.ndarray) -> np.ndarray:
    """Active arm per step: the latest event at or before the step, else ``initial_arm``."""
    arms = np.full(len(grid_ns), arm_index(initial_arm), dtype=np.int64)
    for t, a in sorted(log.events, key=lambda e: e[0]):
        arms[grid_ns >= t] = a
    return arms


def build_demonstration(demo_id: str, task_name: str, joints: JointLog, fiducials: FiducialLog,
                        arm_events: ArmLog, kinematics: RecorderKinematics, *, start_ns: int, end_ns: int,
                        initial_arm: int = ARM_LEFT, object_ids: Sequence[str] | None = None,
                        rate_hz: float = 10.0, smoothing: str = "savgol", is_correction: bool = False,
                        source_bag: str = "") -> Demonstration:
    """The processed demonstration of one recording (steps 1-6 of the module docstring).

    ``start_ns``/``end_ns``: the recording's start and stop times (the node's clock, sim time);
    joint states outside them only anchor the interpolation at the ends. ``object_ids``: the
    task objects in the demonstration (default: every object seen, in order of first sighting).
    Raises :class:`DataError` naming ``demo_id`` on any problem.
    """
    name = f"demonstration {demo_id!r}"
    try:
        if len(joints) == 0:
            raise DataError("no joint states were recorded")
        t_raw, q_raw = joints.arrays()
        if not np.all(np.isfinite(q_raw)):
            raise DataError("joint states contain NaN or inf")
        grid = time_grid(int(start_ns), int(end_ns), rate_hz)
        if len(grid) < 2:
            raise DataError(f"the recording is too short ({(end_ns - start_ns) * 1e-9:.2f} s) for {rate_hz} Hz")
        q = interpolate_joints(t_raw, q_raw, grid)
        index = {n: i for i, n in enumerate(joints.names)}
        poses, grippers = [], []
        for arm in (ARM_LEFT, ARM_RIGHT):
            arm_names = list(kinematics.arm_joint_names[arm])
            missing = [n for n in arm_names if n not in index]
            if missing:
                raise DataError(f"joint states lack the {('left', 'right')[arm]} arm joints {missing}")
            qa = q[:, [index[n] for n in arm_names]]
            if kinematics.fk_batched:
                fk = np.asarray(kinematics.fk(arm, qa), dtype=float).reshape(len(grid), 7)
            else:
                fk = np.array([np.asarray(kinematics.fk(arm, qa[t]), dtype=float).reshape(7) for t in range(len(grid))])
            poses.append(smooth_poses(fk, smoothing))
            gname = kinematics.gripper_joint_names[arm]
            if gname not in index:
                raise DataError(f"joint states lack the gripper joint {gname!r}")
            g = np.array([kinematics.gripper_opening(arm, x) for x in q[:, index[gname]]])
            grippers.append(np.maximum(smooth_series(g[:, None], smoothing)[:, 0], 0.0))
        ids = list(fiducials.object_ids() if object_ids is None else object_ids)
        objects = last_observed_poses(fiducials, ids, grid) if ids else np.zeros((len(grid), 0, 7))
        arms = active_arm_series(arm_events, initial_arm, grid)
        demo = Demonstration(
            demo_id=demo_id, task_name=task_name, times=(grid - grid[0]) * 1e-9,
            left_pose=poses[ARM_LEFT], right_pose=poses[ARM_RIGHT],
            left_gripper=grippers[ARM_LEFT], right_gripper=grippers[ARM_RIGHT], active_arm=arms,
            object_ids=ids, object_poses=objects, joint_names=list(joints.names), joint_positions=q,
            marker_ids=[fiducials.marker_id(o) for o in ids], rate_hz=float(rate_hz), start_ns=int(grid[0]),
            source_bag=source_bag, is_correction=bool(is_correction), frame_id=FRAME_TORSO)
        return demo.validate()
    except DataError as exc:
        msg = str(exc)
        raise DataError(msg if msg.startswith(name) else f"{name}: {msg}") from None


# -- from recorded messages (a bag's raw topics) ----------------------------------------------
JOINT_STATES_TOPIC = "/joint_states"
FIDUCIALS_TOPIC = "/fiducials"
ACTIVE_ARM_TOPIC = "/lfd/active_arm"


def _stamp_ns(header, fallback: int) -> int:
    ns = int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)
    return ns if ns > 0 else int(fallback)


def logs_from_messages(messages) -> tuple[JointLog, FiducialLog, ArmLog]:
    """Raw logs from ``(topic, t_ns, msg)`` triples (rosbags or rclpy message objects).

    Joint states and fiducials are timed by their header stamps (the bag time if a stamp is
    zero); active-arm events (std_msgs/UInt8, no header) by the bag time.
    """
    joints, fiducials, arms = JointLog(), FiducialLog(), ArmLog()
    for topic, t_ns, msg in messages:
        if topic == JOINT_STATES_TOPIC:
            joints.append(_stamp_ns(msg.header, t_ns), list(msg.name), list(msg.position))
        elif topic == FIDUCIALS_TOPIC:
            t = _stamp_ns(msg.header, t_ns)
            for o in msg.objects:
                p = o.pose.pose
                fiducials.append(t, o.object_id, o.marker_id, [p.position.x, p.position.y, p.position.z,
                                                              p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w])
        elif topic == ACTIVE_ARM_TOPIC:
            arms.append(t_ns, int(msg.data))
    return joints, fiducials, arms


# -- bags without (or with a lost) processed demonstration ------------------------------------
# metadata.yaml custom_data keys the recorder writes at start (strings), used to re-derive.
PARAM_KEYS = ("lfd.demo_id", "lfd.task_name", "lfd.rate_hz", "lfd.smoothing", "lfd.initial_arm",
              "lfd.start_ns", "lfd.is_correction", "lfd.object_ids")


def derive_demonstration(bag_path, kinematics: RecorderKinematics | None = None,
                         params: dict[str, str] | None = None) -> "Demonstration":
    """Re-derive the processed demonstration from a bag's raw topics.

    Parameters come from the bag's ``custom_data`` (written by the recorder when it started;
    see :data:`PARAM_KEYS`), overridden by ``params``; the end of the recording is the last
    joint state. This is how ``lfd bag repair`` completes a bag whose recorder was killed, and a
    way to learn from a bag recorded by plain ``ros2 bag record`` of the same topics.
    """
    import pathlib

    from lfd_data import bags

    p = pathlib.Path(bag_path)
    info = bags.bag_custom_data(p)
    info.update(params or {})
    joints, fiducials, arms = logs_from_messages(bags.iter_messages(p, [JOINT_STATES_TOPIC, FIDUCIALS_TOPIC, ACTIVE_ARM_TOPIC]))
    if len(joints) == 0:
        raise DataError(f"bag {p} has no {JOINT_STATES_TOPIC} messages to derive a demonstration from")
    t_raw, _ = joints.arrays()
    start = int(info.get("lfd.start_ns", t_raw[0]))
    ids = [o for o in info.get("lfd.object_ids", "").split(",") if o] or None
    return build_demonstration(
        info.get("lfd.demo_id") or p.name, info.get("lfd.task_name", ""), joints, fiducials, arms,
        kinematics or pr2_recorder_kinematics(), start_ns=start, end_ns=int(t_raw[-1]),
        initial_arm=int(info.get("lfd.initial_arm", ARM_LEFT)), object_ids=ids,
        rate_hz=float(info.get("lfd.rate_hz", 10.0)), smoothing=info.get("lfd.smoothing", "savgol"),
        is_correction=info.get("lfd.is_correction", "false").lower() == "true", source_bag=str(p))
