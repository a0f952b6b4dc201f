"""The simulated PR2 in PyBullet (headless by default, ``gui=True`` for a window).

Frames: ``world`` (z up; the robot's ``base_footprint`` at the scene's robot base pose) and
``torso`` (= ``torso_lift_link``), in which every pose this class returns is expressed. Poses are
``(x, y, z, qx, qy, qz, qw)`` (``lfd_data.geometry``). Arms: ``lfd_data.ARM_LEFT`` (0) / ``ARM_RIGHT``
(1) or "left"/"right". Time is simulated seconds (``sim.time``), advanced only by ``step()``.

API::

    sim = Pr2Sim(scene, gui=False, physics_hz=240, seed=0)
    sim.time; sim.dt; sim.step(n=1)
    sim.joint_names                  # published joints: torso_lift_joint, head_pan/tilt, 7 per arm
                                     # (l_shoulder_pan_joint .. l_wrist_roll_joint, r_...), and the
                                     # four parallel-jaw finger joints (<s>_gripper_l/r_finger_joint, m)
    sim.joint_positions() / sim.joint_velocities()   # (len(joint_names),) in that order
    sim.arm_joint_names(arm); sim.arm_positions(arm) (7,); sim.home_configuration(arm) (7,)
    sim.set_arm_targets(arm, q7, velocities=None)    # position control
    sim.set_gripper_target(arm, opening_m); sim.gripper_opening(arm)   # 0 (closed) .. 0.09 m
    sim.ee_pose(arm)                 # <s>_gripper_tool_frame in the torso frame (ground truth)
    sim.object_poses() -> {id: pose} # torso frame, ground truth
    sim.world_object_poses()         # the same in the world frame
    sim.held_object(arm) -> id | None
    sim.reset(scene=None)            # home posture, objects at the scene's poses
    sim.hold()                       # stop at once: cancel trajectories, hold current positions
    sim.render_head_camera() -> (rgb uint8 (H, W, 3), K (3, 3), camera optical-frame pose in torso)
                                     # CPU renderer (ER_TINY_RENDERER), plus Gaussian sensor noise of
                                     # scene.camera.noise_std grey levels drawn from the seeded rng
    sim.set_trajectory(arm, times, q (N, 7), gripper=None)   # followed by later step() calls
    sim.trajectory_active(arm) -> bool
    sim.execute(arm, times, q, gripper=None, stop_event=None, on_step=None, settle=0.0)
                                     # steps until done; -> False if stop_event was set (then holds)
    sim.camera_matrix(); sim.camera_pose(); sim.link_pose(link_name); sim.torso_pose_world()
    sim.to_torso(world_pose); sim.to_world(torso_pose); sim.gripper_target(arm)
    sim.close()                      # also a context manager

Trajectories: ``times`` (N,) are seconds relative to the moment the trajectory is set; between
samples the targets are interpolated linearly (positions) with the matching feed-forward velocity.

Grasping (documented assist): the pads (friction 1.5, squeezing with up to 40 N) touch the object
physically, but PyBullet's friction alone lets small objects slip and pivot in a parallel-jaw
grip, so a fixed constraint is created between the palm and an object while the gripper is being
closed (target below the current opening) as soon as both finger pads touch that object; from
then on the pads hold at the object's surface instead of squeezing further, and the constraint is
removed as soon as the gripper is commanded to open wider than it was when the grasp was made
(+4 mm). The constraint's force is capped at ``GRASP_MAX_FORCE`` (200 N): a held object pressed
against an obstacle gives way in the hand instead of the solver forcing it through.

Arm targets are clamped to the URDF's joint limits and rate-limited to its joint velocity limits
(the PR2's published values), whether they come from set_arm_targets or a trajectory.

Arms: the PR2's passive gravity counterbalance is not modelled; instead the position controllers
get more torque than the published effort limits (``ARM_FORCE``), which keeps tracking within a
few millimetres at the tool frame.
"""
from __future__ import annotations

import os
import threading
from pathlib import Path
from typing import Callable

import numpy as np
import pybullet as pb

from lfd_data.geometry import pose_compose, pose_inverse, quat_to_matrix
from lfd_data.model import arm_index

from .kinematics import ARM_PREFIX, DEFAULT_URDF, arm_joint_names
from .fiducials import QUAD_SCALE
from .scene import Scene

DATA_DIR = Path(__file__).resolve().parent / "data"
MARKER_DIR = DATA_DIR / "markers"
QUAD_MESH = DATA_DIR / "marker_quad.obj"

GRIPPER_MAX = 0.09
FINGER_FORCE = 40.0
FINGER_SPEED = 0.12          # m/s per finger
ARM_FORCE = np.array([400.0, 400.0, 200.0, 200.0, 60.0, 60.0, 30.0])   # N m
GRASP_MAX_FORCE = 200.0      # N
ARM_ACCEL = 8.0              # rad/s^2, for bare position goals (set_arm_targets)
HEAD_JOINTS = ("head_pan_joint", "head_tilt_joint")
FINGERS = ("gripper_l_finger_joint", "gripper_r_finger_joint")

# Arms at the sides, out of the head camera's view (thesis Ch. 4.5.1: "the robot's arms at its
# sides so that its field of view is unobstructed"): here held out sideways beyond the table,
# outside the camera frustum, gripper pointing down at torso (0.2, 0.9, -0.1), so reaches to the
# table are near-pure translations of a top-down gripper); right arm mirrored.
HOME_LEFT = np.array([1.64, -0.06, 1.39, -0.92, 1.63, -1.74, -2.42])
MIRROR = np.array([-1, 1, -1, 1, -1, 1, -1], float)


def marker_texture_path(marker_id: int) -> Path:
    return MARKER_DIR / f"aruco_4x4_50_{int(marker_id):02d}.png"


def _pose(pos, orn) -> np.ndarray:
    return np.array([*pos, *orn], dtype=float)


class _Trajectory:
    def __init__(self, t0: float, times, q, gripper):
        self.t0 = t0
        self.times = np.asarray(times, float)
        self.q = np.asarray(q, float)
        self.gripper = None if gripper is None else np.asarray(gripper, float)
        dt = np.diff(self.times)
        self.qd = np.diff(self.q, axis=0) / dt[:, None] if len(self.times) > 1 else np.zeros((0, 7))

    @property
    def end(self) -> float:
        return self.t0 + float(self.times[-1])

    def sample(self, t: float):
        tr = t - self.t0
        ts = self.times
        if tr >= ts[-1] or len(ts) == 1:
            g = None if self.gripper is None else float(self.gripper[-1])
            return self.q[-1], np.zeros(7), g, True
        i = int(np.clip(np.searchsorted(ts, tr, side="right") - 1, 0, len(ts) - 2))
        a = (tr - ts[i]) / (ts[i + 1] - ts[i])
        q = self.q[i] + a * (self.q[i + 1] - self.q[i])
        g = None if self.gripper is None else float(self.gripper[i] + a * (self.gripper[i + 1] - self.gripper[i]))
        return q, self.qd[i], g, False


class Pr2Sim:
    """A PR2 at a table in PyBullet: position-controlled arms, parallel-jaw grippers, head camera."""

    def __init__(self, scene: Scene, gui: bool = False, physics_hz: float = 240.0, seed: int = 0,
                 urdf_path: str | Path | None = None):
        if physics_hz <= 0:
            raise ValueError(f"physics_hz must be positive, got {physics_hz}")
        self.seed = int(seed)
        self.rng = np.random.default_rng(self.seed)
        self.dt = 1.0 / float(physics_hz)
        self.gui = bool(gui)
        if self.gui and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
            raise RuntimeError("Pr2Sim(gui=True) needs a display (DISPLAY is not set); use gui=False")
        self._cid = pb.connect(pb.GUI if gui else pb.DIRECT)
        if self._cid < 0:
            raise RuntimeError("cannot connect to PyBullet")
        c = self._cid
        pb.setTimeStep(self.dt, physicsClientId=c)
        pb.setGravity(0, 0, -9.81, physicsClientId=c)
        pb.setPhysicsEngineParameter(numSolverIterations=30, physicsClientId=c)
        self._steps = 0
        self._urdf = Path(urdf_path) if urdf_path is not None else DEFAULT_URDF
        ground = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=[5, 5, 0.05], physicsClientId=c)
        # The floor collides but is not drawn: in the head camera's view it covers a tenth of the
        # image and nearly doubles the CPU renderer's time per frame (190 -> 103 ms, 640 x 480).
        # A body without a visual shape is drawn with its collision shape by PyBullet's renderers,
        # so it gets a transparent one, which TinyRenderer skips.
        self._ground = pb.createMultiBody(0, ground, -1, [0, 0, -0.05], physicsClientId=c)
        pb.changeVisualShape(self._ground, -1, rgbaColor=[0, 0, 0, 0], physicsClientId=c)
        self.scene = scene
        self._robot = pb.loadURDF(str(self._urdf), _pose_pos(scene.robot.base), scene.robot.base[3:],
                                  useFixedBase=True,
                                  flags=pb.URDF_USE_INERTIA_FROM_FILE, physicsClientId=c)
        self._joint_index: dict[str, int] = {}
        self._link_index: dict[str, int] = {"base_footprint": -1}
        for j in range(pb.getNumJoints(self._robot, physicsClientId=c)):
            info = pb.getJointInfo(self._robot, j, physicsClientId=c)
            self._joint_index[info[1].decode()] = j
            self._link_index[info[12].decode()] = j
            pb.changeDynamics(self._robot, j, linearDamping=0.0, angularDamping=0.0, physicsClientId=c)
        self.joint_names = (["torso_lift_joint", *HEAD_JOINTS] + arm_joint_names(0) + arm_joint_names(1)
                            + [p + f for p in ARM_PREFIX for f in FINGERS])
        self._published = [self._joint_index[n] for n in self.joint_names]
        self._arm_idx = [[self._joint_index[n] for n in arm_joint_names(a)] for a in (0, 1)]
        self._finger_idx = [[self._joint_index[p + f] for f in FINGERS] for p in ARM_PREFIX]
        self._finger_links = [set(f) for f in self._finger_idx]   # link index == joint index
        self._arm_lower, self._arm_upper, self._arm_vmax = [], [], []
        for idx in self._arm_idx:
            infos = [pb.getJointInfo(self._robot, j, physicsClientId=c) for j in idx]
            lo = np.array([i[8] for i in infos])
            hi = np.array([i[9] for i in infos])
            cont = hi < lo            # PyBullet reports continuous joints as lower 0 > upper -1
            self._arm_lower.append(np.where(cont, -np.inf, lo))
            self._arm_upper.append(np.where(cont, np.inf, hi))
            self._arm_vmax.append(np.array([i[11] for i in infos]))
        self._last_cmd = [np.zeros(7), np.zeros(7)]
        self._goal = [np.zeros(7), np.zeros(7)]
        self._goal_vel: list[np.ndarray | None] = [None, None]
        self._last_cmd_vel = [np.zeros(7), np.zeros(7)]
        self._palm = [self._link_index[p + "gripper_palm_link"] for p in ARM_PREFIX]
        self._tool = [self._link_index[p + "gripper_tool_frame"] for p in ARM_PREFIX]
        self._torso = self._link_index["torso_lift_link"]
        self._camera_link = self._link_index["head_camera_optical_frame"]
        for fl in self._finger_idx:
            for j in fl:
                pb.changeDynamics(self._robot, j, lateralFriction=1.5, spinningFriction=0.01,
                                  physicsClientId=c)
        self._textures: dict[int, int] = {}
        self._bodies: dict[str, int] = {}
        self._scene_bodies: list[int] = []
        self._traj: list[_Trajectory | None] = [None, None]
        self._gripper_target = [GRIPPER_MAX, GRIPPER_MAX]
        self._grasp: list[tuple[int, str, float] | None] = [None, None]   # (constraint, object, opening)
        # Task models that live in the physics (the table assembly's screw): called after every
        # step / at reset; grasp checks per object id: fn(sim, arm, body) -> "" (the pads really
        # close on it), the reason of a miss (then the pads pass it by until the gripper opens) or
        # None (no grasp: the pads only press on it)
        self._step_hooks: list[Callable[["Pr2Sim"], None]] = []
        self._reset_hooks: list[Callable[["Pr2Sim"], None]] = []
        self._grasp_checks: dict[str, Callable[["Pr2Sim", int, int], str]] = {}
        self._refused: list[int | None] = [None, None]     # body whose grasp was refused, per arm
        self.last_grasp_miss: list[str] = ["", ""]         # reason of each arm's last refused grasp
        self.table_assembly = None
        self._build_scene(scene)
        self.reset()

    # -- set-up ---------------------------------------------------------------------------------
    def _texture(self, marker_id: int) -> int:
        if marker_id not in self._textures:
            path = marker_texture_path(marker_id)
            if not path.exists():
                from .fiducials import write_marker_textures
                write_marker_textures(MARKER_DIR)
            self._textures[marker_id] = pb.loadTexture(str(path), physicsClientId=self._cid)
        return self._textures[marker_id]

    def _build_scene(self, scene: Scene) -> None:
        c = self._cid
        for b in self._scene_bodies:
            pb.removeBody(b, physicsClientId=c)
        self._scene_bodies, self._bodies = [], {}
        t = scene.table
        he = [t.size[0] / 2, t.size[1] / 2, t.size[2] / 2]
        col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=he, physicsClientId=c)
        vis = pb.createVisualShape(pb.GEOM_BOX, halfExtents=he, rgbaColor=list(t.rgba), physicsClientId=c)
        table = pb.createMultiBody(0, col, vis, [t.position[0], t.position[1], t.height - he[2]],
                                   physicsClientId=c)
        pb.changeDynamics(table, -1, lateralFriction=0.8, physicsClientId=c)
        self._scene_bodies.append(table)
        # legs (visual only matters little; they keep the picture honest)
        for sx in (-1, 1):
            for sy in (-1, 1):
                lh = [0.02, 0.02, (t.height - t.size[2]) / 2]
                lc = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=lh, physicsClientId=c)
                lv = pb.createVisualShape(pb.GEOM_BOX, halfExtents=lh, rgbaColor=list(t.rgba), physicsClientId=c)
                pos = [t.position[0] + sx * (he[0] - 0.03), t.position[1] + sy * (he[1] - 0.03), lh[2]]
                self._scene_bodies.append(pb.createMultiBody(0, lc, lv, pos, physicsClientId=c))
        for obj in scene.objects:
            self._bodies[obj.id] = self._make_object(obj)
            self._scene_bodies.append(self._bodies[obj.id])
        self.scene = scene
        self._step_hooks, self._reset_hooks, self._grasp_checks = [], [], {}
        self._refused = [None, None]
        self.table_assembly = None
        if any(o.shape == "leg" for o in scene.objects):
            from .table_assembly import TableAssembly
            self.table_assembly = TableAssembly(self)      # the screw joint, the leg's grasp check

    def _make_object(self, obj) -> int:
        c = self._cid
        rgba = list(obj.rgba)
        if obj.shape == "box":
            he = list(np.asarray(obj.size) / 2)
            col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=he, physicsClientId=c)
            vis = pb.createVisualShape(pb.GEOM_BOX, halfExtents=he, rgbaColor=rgba, physicsClientId=c)
        elif obj.shape == "cylinder":
            r, h = obj.size
            col = pb.createCollisionShape(pb.GEOM_CYLINDER, radius=r, height=h, physicsClientId=c)
            vis = pb.createVisualShape(pb.GEOM_CYLINDER, radius=r, length=h, rgbaColor=rgba, physicsClientId=c)
        elif obj.shape == "leg":       # square leg, screw protruding along -z (table_assembly)
            w, length, sd, sl = obj.size
            zs = -(length / 2 + sl / 2)
            col = pb.createCollisionShapeArray([pb.GEOM_BOX, pb.GEOM_CYLINDER], halfExtents=[[w / 2, w / 2, length / 2], [0, 0, 0]],
                                               radii=[0, sd / 2], lengths=[0, sl],
                                               collisionFramePositions=[[0, 0, 0], [0, 0, zs]], physicsClientId=c)
            vis = pb.createVisualShapeArray([pb.GEOM_BOX, pb.GEOM_CYLINDER], halfExtents=[[w / 2, w / 2, length / 2], [0, 0, 0]],
                                            radii=[0, sd / 2], lengths=[0, sl], visualFramePositions=[[0, 0, 0], [0, 0, zs]],
                                            rgbaColors=[rgba, [0.6, 0.6, 0.62, 1]], physicsClientId=c)
        else:   # container: floor + 4 walls
            sx, sy, sz = obj.size
            w = obj.wall
            hes = [[sx / 2, sy / 2, w / 2], [w / 2, sy / 2, sz / 2], [w / 2, sy / 2, sz / 2],
                   [sx / 2, w / 2, sz / 2], [sx / 2, w / 2, sz / 2]]
            pos = [[0, 0, -sz / 2 + w / 2], [-sx / 2 + w / 2, 0, 0], [sx / 2 - w / 2, 0, 0],
                   [0, -sy / 2 + w / 2, 0], [0, sy / 2 - w / 2, 0]]
            col = pb.createCollisionShapeArray([pb.GEOM_BOX] * 5, halfExtents=hes, collisionFramePositions=pos,
                                               physicsClientId=c)
            vis = pb.createVisualShapeArray([pb.GEOM_BOX] * 5, halfExtents=hes, visualFramePositions=pos,
                                            rgbaColors=[rgba] * 5, physicsClientId=c)
        kw = {}
        if obj.marker is not None:
            side = obj.marker.size * QUAD_SCALE        # black square + the white margin
            mvis = pb.createVisualShape(pb.GEOM_MESH, fileName=str(QUAD_MESH), meshScale=[side, side, 1],
                                        physicsClientId=c)
            off = obj.marker.offset
            kw = dict(linkMasses=[1e-4], linkCollisionShapeIndices=[-1], linkVisualShapeIndices=[mvis],
                      linkPositions=[list(off[:3])], linkOrientations=[list(off[3:])],
                      linkInertialFramePositions=[[0, 0, 0]], linkInertialFrameOrientations=[[0, 0, 0, 1]],
                      linkParentIndices=[0], linkJointTypes=[pb.JOINT_FIXED], linkJointAxis=[[0, 0, 1]])
        body = pb.createMultiBody(max(obj.mass, 0.0), col, vis, list(obj.pose[:3]), list(obj.pose[3:]),
                                  physicsClientId=c, **kw)
        pb.changeDynamics(body, -1, lateralFriction=obj.friction, spinningFriction=0.002,
                          rollingFriction=0.0005, physicsClientId=c)
        if obj.marker is not None:
            pb.changeVisualShape(body, 0, textureUniqueId=self._texture(obj.marker.id),
                                 rgbaColor=[1, 1, 1, 1], physicsClientId=c)
        return body

    # -- time -----------------------------------------------------------------------------------
    @property
    def time(self) -> float:
        return self._steps * self.dt

    def step(self, n: int = 1) -> None:
        """Advance the physics by n fixed steps, following any active trajectories."""
        for _ in range(int(n)):
            for arm in (0, 1):
                tr = self._traj[arm]
                if tr is not None:
                    q, qd, g, done = tr.sample(self.time + self.dt)
                    self._command_arm(arm, q, qd)
                    if g is not None:
                        self.set_gripper_target(arm, g)
                    if done:
                        self._traj[arm] = None
                elif not np.array_equal(self._last_cmd[arm], self._goal[arm]) or np.any(self._last_cmd_vel[arm]):
                    self._apply_arm(arm)
            pb.stepSimulation(physicsClientId=self._cid)
            self._steps += 1
            self._update_grasps()
            for hook in tuple(self._step_hooks):     # a hook may remove itself (or another thread add one)
                hook(self)

    # -- joints ---------------------------------------------------------------------------------
    def arm_joint_names(self, arm) -> list[str]:
        return arm_joint_names(arm)

    def joint_positions(self) -> np.ndarray:
        st = pb.getJointStates(self._robot, self._published, physicsClientId=self._cid)
        return np.array([s[0] for s in st])

    def joint_velocities(self) -> np.ndarray:
        st = pb.getJointStates(self._robot, self._published, physicsClientId=self._cid)
        return np.array([s[1] for s in st])

    def arm_positions(self, arm) -> np.ndarray:
        st = pb.getJointStates(self._robot, self._arm_idx[arm_index(arm)], physicsClientId=self._cid)
        return np.array([s[0] for s in st])

    def home_configuration(self, arm) -> np.ndarray:
        return HOME_LEFT.copy() if arm_index(arm) == 0 else HOME_LEFT * MIRROR

    def _command_arm(self, arm: int, q, qd=None, limit_rate: bool = True) -> None:
        """Position targets, clamped to the joint limits and rate-limited to the PR2's joint
        velocity limits (from the URDF), as the real controllers would."""
        q = np.clip(np.asarray(q, float), self._arm_lower[arm], self._arm_upper[arm])
        self._goal[arm] = q
        self._goal_vel[arm] = None if qd is None else np.clip(qd, -self._arm_vmax[arm], self._arm_vmax[arm])
        if not limit_rate:
            self._last_cmd[arm] = q.copy()
            self._last_cmd_vel[arm] = np.zeros(7)
        self._apply_arm(arm)

    def _apply_arm(self, arm: int) -> None:
        """Send the next step towards the arm's goal (called every physics step). Trajectory
        samples (which come with velocities) are rate-limited; a bare position goal is approached
        with a velocity- and acceleration-limited (trapezoidal) profile that stops at the goal."""
        vmax, dt = self._arm_vmax[arm], self.dt
        last = self._last_cmd[arm]
        d = self._goal[arm] - last
        qd = self._goal_vel[arm]
        if qd is not None:
            q = last + np.clip(d, -vmax * dt, vmax * dt)
            self._last_cmd_vel[arm] = (q - last) / dt
        else:
            v_stop = np.sign(d) * np.minimum(np.abs(d) / dt, np.sqrt(2.0 * ARM_ACCEL * np.abs(d)))
            v_des = np.clip(v_stop, -vmax, vmax)
            v = self._last_cmd_vel[arm] + np.clip(v_des - self._last_cmd_vel[arm], -ARM_ACCEL * dt, ARM_ACCEL * dt)
            q = last + v * dt
            if np.all(np.abs(d) < 1e-6):
                q, v = self._goal[arm].copy(), np.zeros(7)
            self._last_cmd_vel[arm] = v
            qd = v
        self._last_cmd[arm] = q
        pb.setJointMotorControlArray(
            self._robot, self._arm_idx[arm], pb.POSITION_CONTROL, targetPositions=list(q),
            targetVelocities=list(qd), forces=list(ARM_FORCE),
            positionGains=[0.3] * 7, velocityGains=[1.0] * 7, physicsClientId=self._cid)

    def set_arm_targets(self, arm, q, velocities=None) -> None:
        """Position targets for an arm's 7 joints (cancels that arm's trajectory)."""
        a = arm_index(arm)
        q = np.asarray(q, float)
        if q.shape != (7,) or not np.all(np.isfinite(q)):
            raise ValueError(f"arm targets must be 7 finite joint angles, got {q!r}")
        self._traj[a] = None
        self._command_arm(a, q, velocities)

    def set_gripper_target(self, arm, opening_m: float) -> None:
        """Gripper opening target in metres (0 closed .. 0.09 open); the pads squeeze with a capped force."""
        a = arm_index(arm)
        g = float(np.clip(opening_m, 0.0, GRIPPER_MAX))
        if not np.isfinite(g):
            raise ValueError(f"gripper opening must be finite, got {opening_m!r}")
        self._gripper_target[a] = g
        grasp = self._grasp[a]
        if grasp is not None and g <= grasp[2] + 0.004:
            return          # holding: the pads stay on the object (see the grasp assist above)
        for j in self._finger_idx[a]:
            pb.setJointMotorControl2(self._robot, j, pb.POSITION_CONTROL, targetPosition=g / 2,
                                     force=FINGER_FORCE, maxVelocity=FINGER_SPEED, positionGain=0.5,
                                     physicsClientId=self._cid)
        if grasp is not None:
            pb.removeConstraint(grasp[0], physicsClientId=self._cid)
            self._grasp[a] = None

    def gripper_opening(self, arm) -> float:
        st = pb.getJointStates(self._robot, self._finger_idx[arm_index(arm)], physicsClientId=self._cid)
        return float(st[0][0] + st[1][0])

    def gripper_target(self, arm) -> float:
        return self._gripper_target[arm_index(arm)]

    # -- grasping -------------------------------------------------------------------------------
    def _update_grasps(self) -> None:
        c = self._cid
        for a in (0, 1):
            if self._refused[a] is not None:
                self._retry_refused(a)
            if self._grasp[a] is not None:
                continue
            opening = self.gripper_opening(a)
            if self._gripper_target[a] >= opening - 0.002:
                continue        # only while being closed on something
            touching: dict[int, set[int]] = {}
            for cp in pb.getContactPoints(bodyA=self._robot, physicsClientId=c):
                if cp[3] in self._finger_links[a] and cp[2] in self._dynamic_bodies():
                    touching.setdefault(cp[2], set()).add(cp[3])
            for body, links in touching.items():
                if links == self._finger_links[a] and body != self._refused[a]:
                    oid = next(k for k, v in self._bodies.items() if v == body)
                    check = self._grasp_checks.get(oid)
                    miss = check(self, a, body) if check is not None else ""
                    if miss is None:
                        continue        # no grasp, the pads just press on it
                    if miss:
                        self._refuse_grasp(a, body, miss)
                        continue
                    palm = pb.getLinkState(self._robot, self._palm[a], computeForwardKinematics=True,
                                           physicsClientId=c)
                    wp = _pose(palm[0], palm[1])     # constraint frames are relative to the COM frame
                    ob = _pose(*pb.getBasePositionAndOrientation(body, physicsClientId=c))
                    rel = pose_compose(pose_inverse(wp), ob)
                    cons = pb.createConstraint(self._robot, self._palm[a], body, -1, pb.JOINT_FIXED, [0, 0, 0],
                                               list(rel[:3]), [0, 0, 0], list(rel[3:]), [0, 0, 0, 1],
                                               physicsClientId=c)
                    pb.changeConstraint(cons, maxForce=GRASP_MAX_FORCE, physicsClientId=c)
                    self._grasp[a] = (cons, oid, opening)
                    # stop squeezing: hold the pads on the object's surface
                    for j in self._finger_idx[a]:
                        pb.setJointMotorControl2(self._robot, j, pb.POSITION_CONTROL,
                                                 targetPosition=max(0.0, opening / 2 - 0.001),
                                                 force=FINGER_FORCE, maxVelocity=FINGER_SPEED,
                                                 positionGain=0.5, physicsClientId=c)
                    break

    def _refuse_grasp(self, a: int, body: int, reason: str) -> None:
        """A missed grasp (an object's grasp check said the pads do not close flat on it): the
        object slips out between the pads, modelled by letting the pads pass it by (no contact)
        until the gripper is opened again and clear of it."""
        for link in self._finger_links[a]:
            pb.setCollisionFilterPair(self._robot, body, link, -1, 0, physicsClientId=self._cid)
        self._refused[a] = body
        self.last_grasp_miss[a] = reason

    def _retry_refused(self, a: int) -> None:
        body = self._refused[a]
        if self._gripper_target[a] <= self.gripper_opening(a) + 0.004 and self._gripper_target[a] < GRIPPER_MAX - 0.005:
            return          # still closing or closed: the object stays slipped out
        for link in self._finger_links[a]:
            if pb.getClosestPoints(self._robot, body, 0.002, linkIndexA=link, physicsClientId=self._cid):
                return      # a pad still overlaps it
        self._allow_grasp(a)

    def _allow_grasp(self, a: int) -> None:
        body = self._refused[a]
        if body is None:
            return
        for link in self._finger_links[a]:
            pb.setCollisionFilterPair(self._robot, body, link, -1, 1, physicsClientId=self._cid)
        self._refused[a] = None

    def _dynamic_bodies(self) -> set[int]:
        return {self._bodies[o.id] for o in self.scene.objects if not o.static}

    def held_object(self, arm) -> str | None:
        g = self._grasp[arm_index(arm)]
        return None if g is None else g[1]

    # -- poses ----------------------------------------------------------------------------------
    def _link_world(self, link: int) -> np.ndarray:
        if link == -1:
            return _pose(*pb.getBasePositionAndOrientation(self._robot, physicsClientId=self._cid))
        s = pb.getLinkState(self._robot, link, computeForwardKinematics=True, physicsClientId=self._cid)
        return _pose(s[4], s[5])

    def torso_pose_world(self) -> np.ndarray:
        return self._link_world(self._torso)

    def to_torso(self, world_pose) -> np.ndarray:
        return pose_compose(pose_inverse(self.torso_pose_world()), np.asarray(world_pose, float))

    def to_world(self, torso_pose) -> np.ndarray:
        return pose_compose(self.torso_pose_world(), np.asarray(torso_pose, float))

    def ee_pose(self, arm) -> np.ndarray:
        """Ground-truth tool frame pose in the torso frame."""
        return self.to_torso(self._link_world(self._tool[arm_index(arm)]))

    def link_pose(self, link_name: str) -> np.ndarray:
        """Any robot link's pose in the torso frame (for tests against the kinematics)."""
        return self.to_torso(self._link_world(self._link_index[link_name]))

    def world_object_poses(self) -> dict[str, np.ndarray]:
        return {oid: _pose(*pb.getBasePositionAndOrientation(b, physicsClientId=self._cid))
                for oid, b in self._bodies.items()}

    def object_poses(self) -> dict[str, np.ndarray]:
        """Ground-truth object poses (object centre) in the torso frame."""
        inv = pose_inverse(self.torso_pose_world())
        return {oid: pose_compose(inv, p) for oid, p in self.world_object_poses().items()}

    # -- reset / stop ---------------------------------------------------------------------------
    def reset(self, scene: Scene | None = None) -> None:
        """Home posture (arms at the sides), open grippers, objects at the scene's poses.

        Sim time keeps running forward (it is published on /clock)."""
        c = self._cid
        for a in (0, 1):
            if self._grasp[a] is not None:
                pb.removeConstraint(self._grasp[a][0], physicsClientId=c)
                self._grasp[a] = None
            self._traj[a] = None
        if scene is not None:
            self._build_scene(scene)
        sc = self.scene
        fixed = {"torso_lift_joint": sc.robot.torso_lift, "head_pan_joint": sc.robot.head_pan,
                 "head_tilt_joint": sc.robot.head_tilt}
        for name, val in fixed.items():
            j = self._joint_index[name]
            pb.resetJointState(self._robot, j, val, 0.0, physicsClientId=c)
            pb.setJointMotorControl2(self._robot, j, pb.POSITION_CONTROL, targetPosition=val, force=5000,
                                     physicsClientId=c)
        for a in (0, 1):
            for j, v in zip(self._arm_idx[a], self.home_configuration(a)):
                pb.resetJointState(self._robot, j, float(v), 0.0, physicsClientId=c)
            self._command_arm(a, self.home_configuration(a), limit_rate=False)
            for j in self._finger_idx[a]:
                pb.resetJointState(self._robot, j, GRIPPER_MAX / 2, 0.0, physicsClientId=c)
            self.set_gripper_target(a, GRIPPER_MAX)
        for obj in sc.objects:
            b = self._bodies[obj.id]
            pb.resetBasePositionAndOrientation(b, list(obj.pose[:3]), list(obj.pose[3:]), physicsClientId=c)
            pb.resetBaseVelocity(b, [0, 0, 0], [0, 0, 0], physicsClientId=c)
        for a in (0, 1):
            self._allow_grasp(a)
        for hook in self._reset_hooks:
            hook(self)

    def hold(self) -> None:
        """Stop now: cancel trajectories and hold the arms and grippers where they are."""
        for a in (0, 1):
            self._traj[a] = None
            self._command_arm(a, self.arm_positions(a), limit_rate=False)
            self.set_gripper_target(a, min(self._gripper_target[a], self.gripper_opening(a) + 0.002)
                                    if self._grasp[a] is not None else self.gripper_opening(a))

    # -- trajectories ---------------------------------------------------------------------------
    @staticmethod
    def _check_traj(times, q, gripper):
        times = np.asarray(times, float)
        q = np.asarray(q, float)
        if times.ndim != 1 or len(times) == 0 or q.shape != (len(times), 7):
            raise ValueError(f"trajectory needs times (N,) and q (N, 7), got {times.shape} and {q.shape}")
        if not (np.all(np.isfinite(times)) and np.all(np.isfinite(q))):
            raise ValueError("trajectory contains NaN or infinite values")
        if np.any(np.diff(times) <= 0) or times[0] < 0:
            raise ValueError("trajectory times must start at >= 0 and increase strictly")
        if gripper is not None:
            gripper = np.asarray(gripper, float)
            if gripper.shape != times.shape or not np.all(np.isfinite(gripper)):
                raise ValueError(f"gripper must be finite with shape {times.shape}, got {gripper.shape}")
        return times, q, gripper

    def set_trajectory(self, arm, times, q, gripper=None) -> None:
        """Follow a timed joint trajectory from now on (relative times, seconds) during step()."""
        a = arm_index(arm)
        times, q, gripper = self._check_traj(times, q, gripper)
        if times[0] > 0:   # start from where the arm is
            times = np.concatenate([[0.0], times])
            q = np.vstack([self.arm_positions(a), q])
            if gripper is not None:
                gripper = np.concatenate([[self.gripper_opening(a)], gripper])
        self._traj[a] = _Trajectory(self.time, times, q, gripper)

    def trajectory_active(self, arm) -> bool:
        return self._traj[arm_index(arm)] is not None

    def execute(self, arm, times, q, gripper=None, stop_event: threading.Event | None = None,
                on_step: Callable[["Pr2Sim"], None] | None = None, settle: float = 0.0) -> bool:
        """Execute a timed trajectory by stepping the physics; returns False if stop_event was set
        (the arm then holds where it is). ``on_step`` is called after every physics step."""
        a = arm_index(arm)
        self.set_trajectory(a, times, q, gripper)
        end = self._traj[a].end + settle
        while self.time < end - 1e-9:
            if stop_event is not None and stop_event.is_set():
                self.hold()
                return False
            self.step()
            if on_step is not None:
                on_step(self)
        return True

    # -- camera ---------------------------------------------------------------------------------
    def camera_matrix(self) -> np.ndarray:
        cam = self.scene.camera
        f = (cam.height / 2.0) / np.tan(np.deg2rad(cam.fov_deg) / 2.0)
        # Principal point as "calibrated" against PyBullet's TinyRenderer: its pixel grid sits half
        # a pixel off the OpenCV convention horizontally (mean x bias of detections 1.0 -> 0.4 mm).
        return np.array([[f, 0, cam.width / 2.0], [0, f, (cam.height - 1) / 2.0], [0, 0, 1.0]])

    def camera_pose(self) -> np.ndarray:
        """Head camera optical frame (z forward, x right, y down) in the torso frame."""
        return self.to_torso(self._link_world(self._camera_link))

    def render_head_camera(self):
        """(rgb uint8 (H, W, 3), K (3, 3), optical-frame pose in the torso frame) from the head camera."""
        cam = self.scene.camera
        wp = self._link_world(self._camera_link)
        R = quat_to_matrix(wp[3:])
        eye = wp[:3]
        view = pb.computeViewMatrix(list(eye), list(eye + R[:, 2]), list(-R[:, 1]), physicsClientId=self._cid)
        proj = pb.computeProjectionMatrixFOV(cam.fov_deg, cam.width / cam.height, cam.near, cam.far,
                                             physicsClientId=self._cid)
        img = pb.getCameraImage(cam.width, cam.height, view, proj, renderer=pb.ER_TINY_RENDERER,
                                flags=pb.ER_NO_SEGMENTATION_MASK, shadow=0, lightDirection=[0.3, 0.2, 1.0],
                                physicsClientId=self._cid)
        rgb = np.asarray(img[2], dtype=np.uint8).reshape(cam.height, cam.width, 4)[:, :, :3]
        if cam.noise_std > 0:       # sensor noise, seeded (Pr2Sim(seed=...))
            noisy = rgb + self.rng.standard_normal(rgb.shape, dtype=np.float32) * np.float32(cam.noise_std)
            rgb = np.clip(np.rint(noisy), 0, 255).astype(np.uint8)
        else:
            rgb = rgb.copy()
        return rgb, self.camera_matrix(), self.to_torso(wp)

    # -- teardown -------------------------------------------------------------------------------
    def close(self) -> None:
        if self._cid is not None and self._cid >= 0:
            try:
                pb.disconnect(physicsClientId=self._cid)
            except pb.error:
                pass
            self._cid = -1

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __del__(self):
        try:
            self.close()
        except Exception:
            pass


def _pose_pos(p) -> list[float]:
    return [float(v) for v in p[:3]]
