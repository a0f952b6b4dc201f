"""PR2 arm kinematics with Pinocchio, from the same URDF the simulator loads.

Frames: every pose is ``(x, y, z, qx, qy, qz, qw)`` of ``<side>_gripper_tool_frame`` expressed in
``torso_lift_link`` (the "torso" frame of the thesis' demonstrations, Ch. 4.5.1), so the torso lift
height does not matter. Arms are ``lfd_data.ARM_LEFT`` (0, ``l_``) and ``ARM_RIGHT`` (1, ``r_``), or
"left"/"right".

API::

    kin = Pr2Kinematics(urdf_path=None)            # None: the package's data/pr2.urdf
    kin.arm_joint_names(arm) -> list[str]          # 7 PR2 joint names, shoulder_pan .. wrist_roll
    kin.joint_limits(arm) -> (lower (7,), upper (7,))   # +-inf for the continuous rolls
    kin.fk(arm, q) -> pose (7,) or (N, 7)          # q (7,) or (N, 7)
    kin.ik(arm, pose, q_seed, pos_tol=0.005, rot_tol_deg=2.0, max_iters=200, restarts=4)
        -> IkResult(q (7,), ok, pos_err [m], rot_err [deg])   # unpacks as (q, ok, pos_err, rot_err)
    kin.ik_trajectory(arm, poses (N, 7), q_seed, pos_tol=0.005, rot_tol_deg=2.0, max_iters=100,
                      refine_tol=1e-4) -> IkTrajectory(q (N, 7), ok (N,), pos_err (N,), rot_err (N,))
                                                   # also unpacks as (q, ok, pos_err, rot_err)
    kin.torso_pose_in_base(torso_lift) -> pose (7,) of torso_lift_link in base_footprint

One instance is not thread-safe (it reuses Pinocchio's data buffers): use one per thread.

IK is damped least squares (Levenberg-Marquardt style, Wampler 1986): dq = J^T (J J^T + l^2 I)^-1 e
with the 6-D error e (position, rotation vector of R_target R^T, both in torso axes), joints clamped
to their limits after every step and joints pinned at a limit removed from the next step's
Jacobian (active set). Continuous joints (forearm roll, wrist roll) are solved as unbounded
revolute joints and the answer is wrapped to within pi of the seed, so trajectories never jump by
2 pi. ``ik_trajectory`` seeds each solve with the previous solution (smooth, no flips).
"""
from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from lfd_data.geometry import matrix_to_quat, quat_to_matrix
from lfd_data.model import arm_index

DATA_DIR = Path(__file__).resolve().parent / "data"
DEFAULT_URDF = DATA_DIR / "pr2.urdf"

ARM_JOINTS = ("shoulder_pan_joint", "shoulder_lift_joint", "upper_arm_roll_joint", "elbow_flex_joint",
              "forearm_roll_joint", "wrist_flex_joint", "wrist_roll_joint")
ARM_PREFIX = ("l_", "r_")
TORSO_LINK = "torso_lift_link"
CONTINUOUS_BOUND = 1.0e3        # continuous joints become revolute with this (never reached) bound


def arm_joint_names(arm) -> list[str]:
    """The 7 PR2 joint names of an arm, from the shoulder to the wrist."""
    return [ARM_PREFIX[arm_index(arm)] + j for j in ARM_JOINTS]


def tool_frame_name(arm) -> str:
    return ARM_PREFIX[arm_index(arm)] + "gripper_tool_frame"


@dataclass
class IkResult:
    q: np.ndarray
    ok: bool
    pos_err: float      # metres
    rot_err: float      # degrees
    iterations: int = 0

    def __iter__(self):
        return iter((self.q, self.ok, self.pos_err, self.rot_err))


@dataclass
class IkTrajectory:
    q: np.ndarray        # (N, 7)
    ok: np.ndarray       # (N,) bool
    pos_err: np.ndarray  # (N,) metres
    rot_err: np.ndarray  # (N,) degrees

    @property
    def all_ok(self) -> bool:
        return bool(np.all(self.ok))

    def __iter__(self):
        return iter((self.q, self.ok, self.pos_err, self.rot_err))


class _ArmModel:
    """Pinocchio model reduced to one arm's 7 joints (everything else locked at zero)."""

    def __init__(self, full: pin.Model, arm: int):
        names = arm_joint_names(arm)
        keep = {full.getJointId(n) for n in names}
        lock = [j for j in range(1, full.njoints) if j not in keep]
        self.model = pin.buildReducedModel(full, lock, pin.neutral(full))
        self.data = self.model.createData()
        if self.model.nq != 7 or [self.model.names[i] for i in range(1, 8)] != names:
            raise RuntimeError(f"unexpected reduced PR2 arm model: {list(self.model.names)}")
        self.tool = self.model.getFrameId(tool_frame_name(arm))
        self.torso = self.model.getFrameId(TORSO_LINK)
        self.lower = self.model.lowerPositionLimit.copy()
        self.upper = self.model.upperPositionLimit.copy()
        self.continuous = self.upper >= CONTINUOUS_BOUND * 0.999
        self.lower[self.continuous] = -np.inf
        self.upper[self.continuous] = np.inf
        pin.framesForwardKinematics(self.model, self.data, pin.neutral(self.model))
        # The torso placement does not depend on the arm joints.
        self.world_T_torso = self.data.oMf[self.torso].copy()
        self.torso_T_world = self.world_T_torso.inverse()


class Pr2Kinematics:
    """Forward kinematics and damped-least-squares IK for both PR2 arms (Pinocchio)."""

    def __init__(self, urdf_path: str | Path | None = None):
        path = Path(urdf_path) if urdf_path is not None else DEFAULT_URDF
        try:
            xml = path.read_text()
        except OSError as exc:
            raise FileNotFoundError(f"cannot read URDF {path}: {exc}") from exc
        self.urdf_path = path
        # Continuous joints as wide revolute joints: one coordinate per joint (nq == nv == 7).
        root = ET.fromstring(xml)
        for j in root.iter("joint"):
            if j.get("type") == "continuous":
                j.set("type", "revolute")
                lim = j.find("limit")
                lim.set("lower", str(-CONTINUOUS_BOUND))
                lim.set("upper", str(CONTINUOUS_BOUND))
        xml = ET.tostring(root, encoding="unicode")
        full = pin.buildModelFromXML(xml)
        self._arms = [_ArmModel(full, a) for a in (0, 1)]

    # -- joint metadata -------------------------------------------------------------------------
    def arm_joint_names(self, arm) -> list[str]:
        return arm_joint_names(arm)

    def joint_limits(self, arm) -> tuple[np.ndarray, np.ndarray]:
        m = self._arms[arm_index(arm)]
        return m.lower.copy(), m.upper.copy()

    def continuous_mask(self, arm) -> np.ndarray:
        return self._arms[arm_index(arm)].continuous.copy()

    def torso_pose_in_base(self, torso_lift: float = 0.0) -> np.ndarray:
        """Pose of torso_lift_link in base_footprint for a torso lift (m)."""
        T = self._arms[0].world_T_torso
        return np.concatenate([T.translation + [0.0, 0.0, float(torso_lift)], matrix_to_quat(T.rotation)])

    # -- forward kinematics ---------------------------------------------------------------------
    def _tool_in_torso(self, m: _ArmModel, q: np.ndarray) -> pin.SE3:
        pin.framesForwardKinematics(m.model, m.data, q)
        return m.torso_T_world * m.data.oMf[m.tool]

    def fk(self, arm, q) -> np.ndarray:
        """Tool frame pose(s) in the torso frame for joint angles q (7,) or (N, 7)."""
        m = self._arms[arm_index(arm)]
        q = np.asarray(q, dtype=float)
        single = q.ndim == 1
        qs = np.atleast_2d(q)
        if qs.shape[1] != 7 or not np.all(np.isfinite(qs)):
            raise ValueError(f"fk needs finite joint angles of shape (7,) or (N, 7), got {q.shape}")
        out = np.empty((len(qs), 7))
        for i, qi in enumerate(qs):
            T = self._tool_in_torso(m, qi)
            out[i, :3] = T.translation
            out[i, 3:] = matrix_to_quat(T.rotation)
        return out[0] if single else out

    # -- inverse kinematics ---------------------------------------------------------------------
    def _solve(self, m: _ArmModel, target: pin.SE3, q0: np.ndarray, pos_tol: float, rot_tol: float,
               max_iters: int, rot_weight: float = 0.3, damping: float = 0.05, max_step: float = 0.4):
        q = np.clip(q0.copy(), m.lower, m.upper)
        pt, Rt = target.translation, target.rotation
        ep = er = None
        for it in range(max_iters):
            pin.framesForwardKinematics(m.model, m.data, q)
            T = m.data.oMf[m.tool]
            ep = pt - T.translation
            er = pin.log3(Rt @ T.rotation.T)
            pe, re_ = float(np.linalg.norm(ep)), float(np.linalg.norm(er))
            if pe <= pos_tol and re_ <= rot_tol:
                return q, True, pe, re_, it
            J = pin.computeFrameJacobian(m.model, m.data, q, m.tool, pin.LOCAL_WORLD_ALIGNED)
            J = J.copy()
            J[3:] *= rot_weight
            e = np.concatenate([ep, rot_weight * er])
            active = np.ones(7, dtype=bool)
            for _ in range(2):
                Ja = J[:, active]
                lam2 = damping ** 2 * (1.0 + 10.0 * min(1.0, pe + re_))
                dqa = Ja.T @ np.linalg.solve(Ja @ Ja.T + lam2 * np.eye(6), e)
                dq = np.zeros(7)
                dq[active] = dqa
                blocked = ((q <= m.lower + 1e-9) & (dq < 0)) | ((q >= m.upper - 1e-9) & (dq > 0))
                if not np.any(blocked & active):
                    break
                active &= ~blocked
            n = np.linalg.norm(dq)
            if n > max_step:
                dq *= max_step / n
            q = np.clip(q + dq, m.lower, m.upper)
        pin.framesForwardKinematics(m.model, m.data, q)
        T = m.data.oMf[m.tool]
        pe = float(np.linalg.norm(pt - T.translation))
        re_ = float(np.linalg.norm(pin.log3(Rt @ T.rotation.T)))
        return q, (pe <= pos_tol and re_ <= rot_tol), pe, re_, max_iters

    @staticmethod
    def _target(m: _ArmModel, pose) -> pin.SE3:
        pose = np.asarray(pose, dtype=float)
        if pose.shape != (7,) or not np.all(np.isfinite(pose)):
            raise ValueError(f"IK target must be a finite pose (x,y,z,qx,qy,qz,qw), got {pose!r}")
        qn = np.linalg.norm(pose[3:])
        if qn < 1e-9:
            raise ValueError("IK target has a zero quaternion")
        torso_T_tool = pin.SE3(quat_to_matrix(pose[3:] / qn), pose[:3])
        return m.world_T_torso * torso_T_tool

    @staticmethod
    def _wrap_near(m: _ArmModel, q: np.ndarray, seed: np.ndarray) -> np.ndarray:
        q = q.copy()
        c = m.continuous
        q[c] = seed[c] + (q[c] - seed[c] + np.pi) % (2 * np.pi) - np.pi
        return q

    def ik(self, arm, pose, q_seed, pos_tol: float = 0.005, rot_tol_deg: float = 2.0,
           max_iters: int = 200, restarts: int = 4, seed: int = 0) -> IkResult:
        """Joint angles putting the tool frame at ``pose`` (torso frame), starting from ``q_seed``.

        If the solve from the seed fails, up to ``restarts`` random starts within the joint limits
        (``numpy.random.default_rng(seed)``) are tried; the best answer is returned with ``ok``.
        """
        m = self._arms[arm_index(arm)]
        q_seed = np.asarray(q_seed, dtype=float)
        if q_seed.shape != (7,) or not np.all(np.isfinite(q_seed)):
            raise ValueError(f"IK seed must be 7 finite joint angles, got {q_seed!r}")
        target = self._target(m, pose)
        rot_tol = np.deg2rad(rot_tol_deg)
        q, ok, pe, re_, its = self._solve(m, target, q_seed, pos_tol, rot_tol, max_iters)
        best = (q, ok, pe, re_, its)
        if not ok and restarts > 0:
            rng = np.random.default_rng(seed)
            lo = np.where(m.continuous, q_seed - np.pi, m.lower)
            hi = np.where(m.continuous, q_seed + np.pi, m.upper)
            for _ in range(restarts):
                q0 = rng.uniform(lo, hi)
                cand = self._solve(m, target, q0, pos_tol, rot_tol, max_iters)
                if cand[1] or cand[2] + 0.1 * cand[3] < best[2] + 0.1 * best[3]:
                    best = cand
                if cand[1]:
                    break
        q, ok, pe, re_, its = best
        return IkResult(self._wrap_near(m, q, q_seed), bool(ok), pe, float(np.rad2deg(re_)), its)

    def ik_trajectory(self, arm, poses, q_seed, pos_tol: float = 0.005, rot_tol_deg: float = 2.0,
                      max_iters: int = 100, refine_tol: float = 1e-4) -> IkTrajectory:
        """IK for a pose sequence (N, 7), each solve seeded with the previous solution.

        Every pose is solved down to ``refine_tol`` (m, and the matching 0.057 deg per mm) where
        possible, so slow motions are not turned into a staircase by a seed that is already within
        ``pos_tol``; ``ok`` says whether each pose is within ``pos_tol`` / ``rot_tol_deg``."""
        m = self._arms[arm_index(arm)]
        poses = np.asarray(poses, dtype=float)
        if poses.ndim != 2 or poses.shape[1] != 7 or len(poses) == 0:
            raise ValueError(f"ik_trajectory needs poses of shape (N, 7), got {poses.shape}")
        q = np.asarray(q_seed, dtype=float)
        if q.shape != (7,) or not np.all(np.isfinite(q)):
            raise ValueError(f"IK seed must be 7 finite joint angles, got {q!r}")
        rot_tol = np.deg2rad(rot_tol_deg)
        tight_p = min(pos_tol, refine_tol)
        tight_r = min(rot_tol, refine_tol * 1e3 * np.deg2rad(0.057))
        n = len(poses)
        out = IkTrajectory(np.empty((n, 7)), np.zeros(n, bool), np.empty(n), np.empty(n))
        for i, p in enumerate(poses):
            qi, _, pe, re_, _ = self._solve(m, self._target(m, p), q, tight_p, tight_r, max_iters)
            qi = self._wrap_near(m, qi, q)
            ok = pe <= pos_tol and re_ <= rot_tol
            out.q[i], out.ok[i], out.pos_err[i], out.rot_err[i] = qi, ok, pe, np.rad2deg(re_)
            q = qi
        return out
