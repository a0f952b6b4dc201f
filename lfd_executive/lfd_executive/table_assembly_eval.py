"""Thesis Table 5.1 on the table-assembly task (Ch. 5.4.1-5.4.2): ASM, FSA-basic, FSA-split and
FSA-IC replayed in ten novel trial configurations, judged from the simulator's ground truth, with
and without a simulated operator's assists.

Pipeline (in-process, on :class:`lfd_executive.offline.SimRobot`; the same replay core the
executive node runs over DDS):

1. Demonstrations: the bags of ``bags/table_assembly`` (issue 12's recordings) when present; else
   recorded here in-process from B's closed-loop two-arm teacher
   (:func:`record_teacher_demonstration`, the recorder's own processing of joint states, object
   poses and active-arm events, written as demonstration bags), the same configurations
   (``bags/table_assembly/configurations.yaml``: 1-8 the demonstrations, 9 "difficult angle" and
   10 "far away" the two corrections: the nominal grasp that fails there and the correction after it,
   in one recording (the robot records from the beginning of execution, Ch. 5.3.4).
2. Learning (Algorithm 5 steps 1-4, :func:`lfd_executive.learning.learn_task`): segmentation per arm
   with forced breaks at arm switches (lfd_segmentation.core.segment_demonstrations, Ch. 5.3.1),
   frames, a DMP per segment, FSA and its semantic split. FSA-IC (Ch. 5.3.3): the demonstrations
   plus the correction demonstrations re-segmented from scratch and the FSA rebuilt.
3. Replay (Algorithm 5 step 5, :class:`lfd_executive.replay.TaskReplayer`): every primitive is
   executed by the arm of its exemplar's segment; the other arm holds its joint targets (and its
   grasp constraint) while it does (Pr2Sim keeps an idle arm's last targets); the classifiers see
   both arms, both grippers and all objects (Observation.feature_vector, Ch. 5.3.2). A plan the
   arm cannot follow to its end (a far-away leg) is followed as far as the arm reaches
   (:func:`reach_joint_plan`, up to 10 cm short), as the real arm ends fully extended short of
   the grasp point; what happens next (a grasp that closes on nothing or off the leg's centre,
   the FSA's next node) is the trial's.
4. FSA-IC's corrections: the correction bags, or live (:func:`live_corrections`: replay,
   interrupt at the contingency, the teacher's correction from there, relearn from scratch).
5. Judge: :func:`lfd_sim_bridge.table_assembly.judge` (leg screwed in at least 2.5 turns and
   standing freely after release; else its failure reason).

Assists (thesis Ch. 5.4.2: "the operator ... moving an object or the end effector by at most 5 cm
to make up for small perceptual or generalization errors"): :class:`SimulatedOperator`. The
operator watches every primitive and acts, from ground truth, only where a primitive is about to
end or has ended beside what it needed to bring about:

* a grasp (at the plan's first sample that closes the gripper, before it closes): if the pads are
  within the grasp check's 15 deg of the leg's faces but its axis lies 8 mm - 5 cm off the pads'
  middle in the closing direction (or the pads are past its end), the operator slides the lying
  leg (in the table's plane) under the pads, a move of at most 5 cm, counted; the gripper then
  closes as planned and the grasp check decides as always;
* an insertion (after a primitive, the leg in the hand, upright within 10 deg, the screw tip on
  the board (at most 2 cm above the hole's mouth) 3 mm - 5 cm off the hole's axis, not engaged): the
  operator slides the tabletop by the tip's lateral offset (at most 5 cm, counted), so that the
  hole is under the tip; the screw joint decides engagement as always;
* a screw held over the hole (after a primitive, the leg in the hand, upright within 10 deg, the tip
  within the joint's 3 mm of the hole's axis but more than its 2 mm window and at most 5 cm above
  the mouth, not engaged): the operator pushes the end effector holding the leg straight down to
  1 mm below the mouth (a move of at most 5 cm, counted). This is the generalisation error the
  carry-and-search primitive leaves: its goal is the gripper's pose in the tabletop's frame, and the
  teacher grasps the leg anywhere from 10.7 mm below to 10.4 mm above its centre (the gripper's
  height over the upright leg's centre at the arm switch, measured on the 8 shipped bags), so a
  replayed tip can end up to ~2 cm above the hole.

Nothing else: the operator never turns the leg, never closes a gripper, never moves anything
further than 5 cm, and at most ``max_assists`` times per trial. A trial is judged exactly as
without assists.
"""
from __future__ import annotations

import pathlib
import time

import numpy as np

from lfd_data import DataError

TASK = "table_assembly"
DEMO_CONFIGS = 8              # configurations 1-8 of bags/table_assembly/configurations.yaml
CORRECTIONS = {"difficult_angle": 8, "far_away": 9}   # 0-based index of the configuration of each correction
# Perception in the replays: the objects' ground-truth poses, as in the demonstrations (the shipped
# bags were recorded with ground-truth fiducials, bags/README.md). With the head camera's detections
# the held leg's marker is out of view once the leg stands upright, and the replay keeps its last
# detection (offline.SimRobot), where it lay before the carry: the right arm's grasp of the leg's top,
# in the leg's frame, then went 16 cm beside it (trial 1, measured).
USE_FIDUCIALS = False
PERCEPTION = "ground-truth object poses (as the demonstrations were recorded)"
GOAL_THRESHOLD = 0.002        # m: a DMP plan ends this close to its goal (the replay's default, 1 cm, may end a
#                               plan further from its goal than the screw's 2-3 mm engagement window)


# -- demonstrations -----------------------------------------------------------------------------------

class DemonstrationRecording:
    """What the demonstration recorder logs while the sim runs, as demo_recorder_node does: joint
    states at ``joint_rate_hz``, the objects' poses (ground truth) at ``object_rate_hz``, an
    active-arm event as each motion starts (the bridge's /lfd/active_arm). It starts where it is
    made and logs every physics step passed to :meth:`log` (``Pr2Sim.execute(on_step=...)``), so one
    recording can hold the robot's own replay and the teacher's correction after it (thesis Ch.
    5.3.4: the robot records "from the beginning of execution" and the correction trajectory is
    that recording plus the demonstration of the remainder of the task)."""

    def __init__(self, sim, joint_rate_hz: float = 50.0, object_rate_hz: float = 10.0) -> None:
        from lfd_sim_bridge import recording as rec

        self.joints, self.fiducials, self.arms = rec.JointLog(), rec.FiducialLog(), rec.ArmLog()
        self.every = max(1, int(round(1.0 / (sim.dt * joint_rate_hz))))
        self.obj_every = max(1, int(round(1.0 / (sim.dt * object_rate_hz))))
        self.count = 0
        self.start_ns = int(round(sim.time * 1e9))
        self.start_s = float(sim.time)
        self.first_arm: int | None = None
        self.log(sim)

    def log(self, s) -> None:
        from lfd_executive.offline import _joint_state

        t = int(round(s.time * 1e9))
        if self.count % self.every == 0:
            self.joints.append(t, *_joint_state(s))
        if self.count % self.obj_every == 0:
            for oid, p in s.object_poses().items():
                self.fiducials.append(t, oid, -1, p)
        self.count += 1

    def arm(self, sim, arm: int) -> None:
        """A motion of ``arm`` starts now."""
        if self.first_arm is None:
            self.first_arm = int(arm)
        self.arms.append(int(round(sim.time * 1e9)), int(arm))

    def execute(self, sim, arm: int, times, q, gripper, **kwargs) -> bool:
        """Execute a motion of ``arm`` in the sim (``Pr2Sim.execute``), recorded: its active-arm
        event and every physics step."""
        self.arm(sim, arm)
        return sim.execute(arm, times, q, gripper, on_step=self.log, **kwargs)

    def idle(self, sim, seconds: float) -> None:
        for _ in range(int(round(seconds / sim.dt))):
            sim.step()
            self.log(sim)

    def demonstration(self, sim, demo_id: str, kinematics, is_correction: bool = False):
        from lfd_sim_bridge import recording as rec

        rk = rec.RecorderKinematics(arm_joint_names=[kinematics.arm_joint_names(0), kinematics.arm_joint_names(1)],
                                    fk=kinematics.fk, gripper_joint_names=rec.GRIPPER_JOINTS)
        return rec.build_demonstration(demo_id, TASK, self.joints, self.fiducials, self.arms, rk, start_ns=self.start_ns,
                                       end_ns=int(round(sim.time * 1e9)), object_ids=["tabletop", "leg"],
                                       initial_arm=self.first_arm or 0, is_correction=is_correction)


def record_teacher_demonstration(sim, demo_id: str, seed: int, kinematics, *, from_current_state: bool = False,
                                 is_correction: bool = False, variant: str = "", joint_rate_hz: float = 50.0,
                                 object_rate_hz: float = 10.0, recording: DemonstrationRecording | None = None):
    """Let B's closed-loop two-arm teacher (lfd_sim_bridge.table_teacher) demonstrate the table
    assembly from the sim's current state and record it as demo_recorder_node does
    (:class:`DemonstrationRecording`; one begun before, e.g. of the replay a correction follows,
    when given). Returns (Demonstration, steps), the teacher's steps in the recording's time.

    Object poses come from ground truth here (rendering the head camera 10 times a second would
    triple the cost on this machine); the replay observes the objects through the fiducials.
    """
    from lfd_sim_bridge.table_teacher import table_assembly_motions

    rec = recording if recording is not None else DemonstrationRecording(sim, joint_rate_hz, object_rate_hz)
    steps = []
    for m in table_assembly_motions(sim, np.random.default_rng(seed), variant=variant,
                                    from_current_state=from_current_state, kinematics=kinematics):
        t_m = sim.time - rec.start_s
        steps += [(n, t_m + a - m.times[0], t_m + b - m.times[0]) for n, a, b in m.steps]
        rec.execute(sim, m.arm, m.times - m.times[0], m.q, m.gripper)
    return rec.demonstration(sim, demo_id, kinematics, is_correction=is_correction), steps


def record_demonstration_set(out_dir, seed: int = 0, corrections: bool = True, only: list[int] | None = None,
                             log=print) -> list[pathlib.Path]:
    """Record the 8 demonstrations (and the 2 corrections) as bags in ``out_dir``: ta_01..ta_08,
    ta_corr_difficult_angle, ta_corr_far_away. A correction: one recording of the nominal grasp (the
    stand-in for the replay before the operator interrupted) and the teacher's correction from the
    state it left (thesis Ch. 5.3.4: recorded from the beginning of execution)."""
    from lfd_data.bags import write_demonstration_bag
    from lfd_sim_bridge import table_assembly as ta
    from lfd_sim_bridge.kinematics import Pr2Kinematics
    from lfd_sim_bridge.scene import load_configurations, load_scene
    from lfd_sim_bridge.sim import Pr2Sim
    from lfd_sim_bridge.table_teacher import table_assembly_motions
    from lfd_sim_bridge.teacher import TeacherError

    root = pathlib.Path(__file__).resolve().parents[2]
    name, configs = load_configurations(root / "bags" / "table_assembly" / "configurations.yaml")
    scene = load_scene(name)
    kin = Pr2Kinematics()
    out = pathlib.Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    jobs = [(f"ta_{i + 1:02d}", i, False) for i in range(DEMO_CONFIGS)]
    if corrections:
        jobs += [(f"ta_corr_{g}", i, True) for g, i in CORRECTIONS.items()]
    written = []
    for demo_id, i, corr in jobs:
        if only is not None and i not in only:
            continue
        path = out / demo_id
        if path.exists():
            written.append(path)
            continue
        t0 = time.perf_counter()
        for attempt in range(3):     # a person's demonstration that went wrong is not kept: demonstrate again
            s = seed + i + 100 * attempt
            with Pr2Sim(scene.with_object_poses(configs[i]), seed=s) as sim:
                try:
                    recording = None
                    if corr:   # the failed attempt, recorded with the correction (as lfd record --correction-after)
                        recording = DemonstrationRecording(sim)
                        for m in table_assembly_motions(sim, s + 5000, variant="nominal_grasp", kinematics=kin):
                            recording.execute(sim, m.arm, m.times - m.times[0], m.q, m.gripper)
                        recording.idle(sim, 0.3)
                    demo, _ = record_teacher_demonstration(sim, demo_id, s, kin, from_current_state=corr,
                                                           is_correction=corr, recording=recording)
                except TeacherError as exc:
                    log(f"{demo_id}: teacher seed {s} failed ({exc}); demonstrating again")
                    continue
                sim.step(int(round(1.0 / sim.dt)))
                verdict = ta.judge(sim)
            if verdict.success:
                break
            log(f"{demo_id}: teacher seed {s}: {verdict}; demonstrating again")
        else:
            raise DataError(f"{demo_id}: the teacher failed 3 times in configuration {i + 1}")
        write_demonstration_bag(path, demo)
        written.append(path)
        log(f"{demo_id}: teacher seed {s}, {demo.num_steps} steps, {len(demo.arm_switches)} arm switches, teacher {verdict}, "
            f"{time.perf_counter() - t0:.0f} s")
    return written


# -- the simulated operator ---------------------------------------------------------------------------

MAX_ASSIST_MOVE = 0.05        # m: the thesis' rule, "by at most 5 cm"
GRASP_BESIDE = 0.008          # m: pads further than this off the leg's axis (closing direction) close beside it
PAD_MIDDLE = -0.015           # m along the tool x axis: the middle of the pads (table_assembly.PAD_SPAN)


class SimulatedOperator:
    """The operator of Table 5.1's assists (module doc): at most ``MAX_ASSIST_MOVE`` per move, only
    to put a grasp or an insertion that ended beside its target onto it; every move counted."""

    def __init__(self, enabled: bool = True, max_assists: int = 6, kinematics=None) -> None:
        self.enabled, self.max_assists = enabled, max_assists
        self.kinematics = kinematics      # for pressing a held leg down (the arm moved by IK); None: no press
        self.moves: list[dict] = []

    @property
    def count(self) -> int:
        return len(self.moves)

    def _allowed(self) -> bool:
        return self.enabled and self.count < self.max_assists

    def _move_body(self, sim, oid: str, delta_xy: np.ndarray, why: str) -> None:
        import pybullet as pb

        body = sim._bodies[oid]
        pos, orn = pb.getBasePositionAndOrientation(body, physicsClientId=sim._cid)
        # delta in the torso frame's xy == the world's (the torso is only lifted, not turned)
        new = np.asarray(pos, float) + np.r_[delta_xy, 0.0]
        pb.resetBasePositionAndOrientation(body, list(new), orn, physicsClientId=sim._cid)
        pb.resetBaseVelocity(body, [0, 0, 0], [0, 0, 0], physicsClientId=sim._cid)
        self.moves.append({"time": round(float(sim.time), 2), "object": oid,
                           "distance_m": round(float(np.linalg.norm(delta_xy)), 4), "why": why})

    def before_close(self, sim, arm: int) -> None:
        """The gripper is about to close: if the leg lies beside the pads (module doc), the
        operator slides the leg between them."""
        from lfd_sim_bridge import table_assembly as ta

        if not self._allowed() or sim.held_object(0) == ta.LEG_ID or sim.held_object(1) == ta.LEG_ID:
            return
        if sim.table_assembly.screw.state.engaged:
            return
        tool = sim.to_torso(sim._link_world(sim._tool[arm]))
        off = grasp_assist_offset(tool, sim.object_poses()[ta.LEG_ID])
        if off is not None:
            self._move_body(sim, ta.LEG_ID, off, f"the {'left' if arm == 0 else 'right'} gripper closing "
                            f"{np.linalg.norm(off) * 100:.1f} cm beside the leg's grasp point")

    def after_primitive(self, sim, arm: int) -> None:
        """A primitive ended: if the held leg's screw tip is on the board beside the hole (module
        doc), the operator slides the tabletop so that the hole is under the tip."""
        from lfd_sim_bridge import table_assembly as ta

        if not self._allowed() or sim.held_object(arm) != ta.LEG_ID:
            return
        screw = sim.table_assembly.screw
        leg, top = screw.poses()          # world frame
        off = insertion_assist_offset(leg, top, screw.tip_in_leg, screw.state.engaged)
        if off is not None:
            self._move_body(sim, ta.TABLETOP_ID, off, f"the screw tip {np.linalg.norm(off) * 100:.1f} cm beside the hole")
            sim.step(int(round(0.2 / sim.dt)))   # the joint decides engagement as always
        if not self._allowed() or self.kinematics is None or sim.held_object(arm) != ta.LEG_ID:
            return
        leg, top = screw.poses()
        drop = press_assist_depth(leg, top, screw.tip_in_leg, screw.state.engaged)
        if drop is not None:
            self._press_down(sim, arm, drop)

    def _press_down(self, sim, arm: int, drop: float) -> None:
        """Move the end effector holding the leg straight down by ``drop`` (m) in 1 s, as an operator
        pushing the arm: IK of the lowered tool pose, the gripper as it is; counted as one move."""
        q0 = sim.arm_positions(arm)
        tool = np.asarray(self.kinematics.fk(arm, q0), float)
        a = np.linspace(0.0, 1.0, 11)[1:]
        poses = np.tile(tool, (len(a), 1))
        poses[:, 2] -= drop * a
        ik = self.kinematics.ik_trajectory(arm, poses, q0)
        if not ik.all_ok:
            return                        # the operator cannot push the arm there either
        sim.execute(arm, a * 1.0, ik.q, None, settle=0.2)
        self.moves.append({"time": round(float(sim.time), 2), "object": f"{('left', 'right')[arm]} end effector",
                           "distance_m": round(float(drop), 4),
                           "why": f"the held screw tip {drop * 1000:.0f} mm above the hole's mouth"})


def grasp_assist_offset(tool: np.ndarray, leg: np.ndarray) -> np.ndarray | None:
    """The operator's slide (xy, m) of a lying leg that puts its axis between the pads of a gripper
    about to close at ``tool`` (both poses in one frame, z up), or None: no slide when the pads are
    already on it (within ``GRASP_BESIDE`` of the axis, between its ends), none when the slide would
    be longer than ``MAX_ASSIST_MOVE``, none when the pads are more than the grasp check's angle off
    the leg's faces (a turn of the leg, not a small move, would be needed)."""
    from lfd_data.geometry import quat_to_matrix
    from lfd_sim_bridge import table_assembly as ta

    Rt, Rl = quat_to_matrix(np.asarray(tool[3:], float)), quat_to_matrix(np.asarray(leg[3:], float))
    closing, axis = Rt[:, 1], Rl[:, 2]
    cos_a = max(abs(float(closing @ Rl[:, 0])), abs(float(closing @ Rl[:, 1])))
    if np.degrees(np.arccos(np.clip(cos_a, -1, 1))) > ta.GRASP_MAX_MISALIGN_DEG:
        return None
    mid = np.asarray(tool[:3], float) + PAD_MIDDLE * Rt[:, 0]
    reach = ta.LEG_LENGTH / 2 - 0.03
    s_raw = float((mid - leg[:3]) @ axis)
    nearest = leg[:3] + float(np.clip(s_raw, -reach, reach)) * axis
    off = mid - nearest
    off[2] = 0.0                        # on the table: the operator slides it, does not lift it
    beside = abs(float(off @ closing)) > GRASP_BESIDE or abs(s_raw) > reach
    if not beside or np.linalg.norm(off) > MAX_ASSIST_MOVE:
        return None
    return off[:2]


def insertion_assist_offset(leg: np.ndarray, top: np.ndarray, tip_in_leg: np.ndarray, engaged: bool) -> np.ndarray | None:
    """The operator's slide (xy, m) of the tabletop that puts the hole under the held leg's screw
    tip (world poses), or None: none once engaged, none unless the tip is on the board (at most 2 cm
    above the hole's mouth, not deeper than the joint's window), the leg upright within the joint's
    tolerance and the tip 3 mm (the joint's tolerance: it would slide in by itself) to 5 cm off the
    hole's axis."""
    from lfd_data.geometry import quat_to_matrix
    from lfd_sim_bridge import table_assembly as ta

    if engaged:
        return None
    Rl, Rt = quat_to_matrix(np.asarray(leg[3:], float)), quat_to_matrix(np.asarray(top[3:], float))
    n = Rt[:, 2]
    tip = leg[:3] + Rl @ tip_in_leg
    hole = top[:3] + Rt @ ta.HOLE_IN_TOP
    d = tip - hole
    depth = -float(d @ n)
    lateral = float(np.linalg.norm(d - (d @ n) * n))
    tilt = float(np.degrees(np.arccos(np.clip(Rl[:, 2] @ n, -1, 1))))
    if not (ta.HOLE_TOLERANCE < lateral <= MAX_ASSIST_MOVE and -0.02 <= depth <= ta.HOLE_BELOW
            and tilt <= ta.UPRIGHT_TOLERANCE_DEG):
        return None
    return d[:2]


def press_assist_depth(leg: np.ndarray, top: np.ndarray, tip_in_leg: np.ndarray, engaged: bool) -> float | None:
    """How far (m) the operator pushes the end effector holding the leg down so that its screw tip,
    over the hole, reaches the hole's mouth (world poses), or None: none once engaged, none unless
    the tip is within the joint's lateral tolerance of the hole's axis (else the tabletop slide comes
    first), the leg upright within the joint's tolerance and the tip more than the joint's window
    (2 mm) and at most ``MAX_ASSIST_MOVE`` above the mouth. The push ends 1 mm below the mouth, inside
    the joint's engagement window; the joint decides as always."""
    from lfd_sim_bridge import table_assembly as ta

    if engaged:
        return None
    off = ta.screw_tip_offset(leg, top, tip_in_leg)
    height, lateral, tilt = -off["depth"], off["lateral"], off["tilt_deg"]
    if not (lateral <= ta.HOLE_TOLERANCE and ta.HOLE_ABOVE < height and height + 0.001 <= MAX_ASSIST_MOVE
            and tilt <= ta.UPRIGHT_TOLERANCE_DEG):
        return None
    return height + 0.001


REACH_SHORT_LIMIT = 0.10     # m: a plan whose poses the arm misses by more than this is not executed at all


def reach_joint_plan(kinematics, arm: int, plan, q_seed):
    """(joint plan, "") for a plan the arm can follow; for one it cannot (some poses beyond its
    reach), the arm goes as far as it reaches: the plan's poses replaced by those of the IK's
    nearest solutions (each seeded with the previous), as the real arm's controller ends fully
    extended short of a grasp point it cannot reach (thesis Ch. 5.4.2's far-away leg); the second
    element then says how far short. Raises replay.Unreachable beyond ``REACH_SHORT_LIMIT``."""
    from copy import copy

    from lfd_executive.replay import Unreachable, joint_plan

    try:
        return joint_plan(kinematics, arm, plan, q_seed), ""
    except Unreachable as exc:
        ik = kinematics.ik_trajectory(arm, plan.poses, q_seed)
        worst = float(np.max(ik.pos_err))
        if not np.isfinite(worst) or worst > REACH_SHORT_LIMIT:
            raise
        reached = copy(plan)
        reached.poses = np.array([kinematics.fk(arm, q) for q in ik.q], float)
        return joint_plan(kinematics, arm, reached, q_seed), f"{exc}: went as far as the arm reaches ({worst * 1000:.0f} mm short)"


def make_operator_robot(sim, kinematics, object_ids, operator: SimulatedOperator, use_fiducials: bool = True):
    """The replay Robot on ``sim`` (offline.SimRobot) with ``operator`` watching every primitive."""
    from lfd_executive.offline import SimRobot

    class OperatorRobot(SimRobot):
        def execute_plan(self, arm, plan, cancel):
            jp, short = reach_joint_plan(self.kinematics, arm, plan, self.sim.arm_positions(arm))
            if short:
                self.short.append(short)
            g = jp.grippers
            closing = np.flatnonzero((g[1:] <= 0.0) & (g[:-1] > 0.0))
            parts = [(0, len(g))] if not len(closing) else [(0, int(closing[0]) + 1), (int(closing[0]), len(g))]
            for n, (a, b) in enumerate(parts):
                if n == 1:
                    operator.before_close(self.sim, arm)
                t = jp.times[a:b] - jp.times[a]
                if not self.sim.execute(arm, t if n == 0 else t + 1e-3, jp.positions[a:b], jp.grippers[a:b],
                                        stop_event=cancel, settle=0.3 if n == len(parts) - 1 else 0.0):
                    return False, "interrupted"
            operator.after_primitive(self.sim, arm)
            return True, short

    robot = OperatorRobot(sim, kinematics, object_ids, use_fiducials=use_fiducials)
    robot.short = []           # the plans the arm could not fully follow (reach_joint_plan)
    return robot


# -- trials -------------------------------------------------------------------------------------------

METHOD_COLUMNS = (("asm", "asm", "model"), ("fsa-basic", "fsa-basic", "model"), ("fsa-split", "fsa-split", "model"),
                  ("fsa-ic", "fsa-split", "model_ic"))     # column name, sequencer, which model
NOVEL = pathlib.Path(__file__).resolve().parent / "data" / "table_assembly_novel.yaml"


def load_trials(path=NOVEL) -> list[dict]:
    """[{index, group, configuration}] of a table-assembly configurations file (its 'groups' list
    names each configuration's trial group; without one every trial is 'unnamed')."""
    import yaml

    from lfd_sim_bridge.scene import load_configurations

    name, configs = load_configurations(path)
    if name != TASK:
        raise DataError(f"{path}: scene {name!r}, expected {TASK!r}")
    groups = (yaml.safe_load(pathlib.Path(path).read_text()) or {}).get("groups") or ["unnamed"] * len(configs)
    if len(groups) != len(configs):
        raise DataError(f"{path}: {len(groups)} groups for {len(configs)} configurations")
    return [{"index": i + 1, "group": str(g), "configuration": c} for i, (g, c) in enumerate(zip(groups, configs))]


def run_trial(model, method: str, configuration: dict, *, assists: bool, seed: int, kinematics=None,
              use_fiducials: bool = USE_FIDUCIALS, timeout: float = 900.0, max_primitives: int = 0) -> dict:
    """One trial: a fresh simulator in ``configuration``, the model replayed with ``method``
    (Algorithm 5 step 5), the operator (assists on or off), then the judge after 1 s of settling."""
    from lfd_sim_bridge import table_assembly as ta
    from lfd_sim_bridge.kinematics import Pr2Kinematics
    from lfd_sim_bridge.scene import load_scene
    from lfd_sim_bridge.sim import Pr2Sim

    from lfd_executive.replay import TaskReplayer

    kin = kinematics or Pr2Kinematics()
    operator = SimulatedOperator(enabled=assists, kinematics=kin)
    t0 = time.perf_counter()
    with Pr2Sim(load_scene(TASK).with_object_poses(configuration), seed=seed) as sim:
        sim.step(int(round(0.3 / sim.dt)))       # the scene settles
        robot = make_operator_robot(sim, kin, model.demonstrations[0].object_ids, operator, use_fiducials)
        replayer = TaskReplayer(model, robot, method=method, max_primitives=max_primitives, goal_threshold=GOAL_THRESHOLD)
        states = []
        result = replayer.run(timeout=timeout, progress=lambda record, n: states.append(scene_state(sim)))
        sim.hold()
        sim.step(int(round(1.0 / sim.dt)))
        # a replay stopped by a plan the arm cannot follow before it ever held the leg: out of reach
        # (the judge's reason for it), as the far-away trials fail on the real robot
        # (or one that went only as far as the arm reaches, and the leg was never held)
        never_held = not sim.table_assembly.screw.state.leg_ever_held
        reach = result.message if result.message.startswith("unreachable") and never_held else \
            (robot.short[0] if robot.short and never_held else "")
        verdict = ta.judge(sim, reach)
        sim_time = sim.time
    return {"success": bool(verdict.success), "assists": operator.count, "assist_moves": operator.moves,
            "reason": verdict.reason.split(":")[0] if verdict.reason else "", "verdict": str(verdict),
            "replay_reached_end": bool(result.success), "replay_message": result.message,
            "primitives": [{"node": r.node, "exemplar": r.exemplar, "arm": r.arm, "frame": r.coordinate_frame, "success": r.success,
                            "detail": r.detail, "after": after} for r, after in zip(result.executed, states)],
            "sim_s": round(sim_time, 1), "wall_s": round(time.perf_counter() - t0, 1)}


def scene_state(sim) -> dict:
    """Ground truth after a primitive, for the report's account of where a trial went wrong: the
    screw (engaged, depth, turns), who holds the leg, the leg's position and tilt, the tip's offset from the hole."""
    from lfd_sim_bridge import table_assembly as ta

    st = sim.table_assembly.screw.state
    m = sim.table_assembly.screw.measure()
    return {"engaged": bool(st.engaged), "depth_mm": round(1000 * float(m["depth"]), 1), "turns": round(float(st.turns), 2),
            "leg_held_by": [("left", "right")[a] for a in (0, 1) if sim.held_object(a) == ta.LEG_ID],
            "leg": [round(float(x), 3) for x in sim.world_object_poses()[ta.LEG_ID][:3]],
            "tilt_deg": round(float(m["tilt_deg"]), 1), "lateral_mm": round(1000 * float(m["lateral"]), 1),
            "grasp_miss": {("left", "right")[a]: sim.last_grasp_miss[a] for a in (0, 1) if sim.last_grasp_miss[a]}}


def live_correction(model, configuration: dict, demo_id: str, seed: int, kinematics=None, use_fiducials: bool = USE_FIDUCIALS,
                    timeout: float = 900.0):
    """Thesis Ch. 5.3.3, Algorithm 5 step 6, in-process: replay ``model`` with FSA-split in
    ``configuration``; the operator interrupts at the contingency (a primitive that closed a gripper
    ended with the leg in no hand, or the replay stopped before the leg was ever held) and the
    teacher demonstrates the correction from the state the robot is in; the correction
    demonstration is the recording of the replay from its beginning and the teacher's correction
    (Ch. 5.3.4). Returns (Demonstration or None when no contingency arose, what happened)."""
    import threading

    from lfd_sim_bridge import table_assembly as ta
    from lfd_sim_bridge.kinematics import Pr2Kinematics
    from lfd_sim_bridge.scene import load_scene
    from lfd_sim_bridge.sim import Pr2Sim
    from lfd_sim_bridge.teacher import TeacherError

    from lfd_executive.offline import SimRobot
    from lfd_executive.replay import TaskReplayer, joint_plan

    kin = kinematics or Pr2Kinematics()
    with Pr2Sim(load_scene(TASK).with_object_poses(configuration), seed=seed) as sim:
        sim.step(int(round(0.3 / sim.dt)))
        # the robot records from the beginning of execution (thesis Ch. 5.3.4): the correction is
        # this replay up to the interruption and the teacher's demonstration of the rest
        recording = DemonstrationRecording(sim)

        class RecordedRobot(SimRobot):
            def execute_plan(self, arm, plan, cancel):
                jp = joint_plan(self.kinematics, arm, plan, self.sim.arm_positions(arm))
                done = recording.execute(self.sim, arm, jp.times, jp.positions, jp.grippers, stop_event=cancel,
                                         settle=0.3)
                return (True, "") if done else (False, "interrupted")

        robot = RecordedRobot(sim, kin, model.demonstrations[0].object_ids, use_fiducials=use_fiducials)
        cancel = threading.Event()
        why = []

        def watch(record, n):
            closed = sim.gripper_target(record.arm) < 0.005
            held = any(sim.held_object(a) == ta.LEG_ID for a in (0, 1))
            if closed and not held and not sim.table_assembly.screw.state.leg_ever_held:
                why.append(f"after {record.node} the {('left', 'right')[record.arm]} gripper is closed on nothing "
                           f"({sim.last_grasp_miss[record.arm] or 'the leg out of reach'})")
                cancel.set()

        result = TaskReplayer(model, robot, method="fsa-split", goal_threshold=GOAL_THRESHOLD).run(timeout=timeout, progress=watch, cancel=cancel)
        sim.hold()
        if not why:
            if sim.table_assembly.screw.state.leg_ever_held or result.success:
                return None, {"interrupted": False, "replay": result.message}
            why.append(f"the replay stopped before the leg was held ({result.message})")
        info = {"interrupted": True, "why": why[0], "replay": result.message}
        try:
            demo, _ = record_teacher_demonstration(sim, demo_id, seed, kin, from_current_state=True, is_correction=True,
                                                   recording=recording)
        except TeacherError as exc:
            info["teacher"] = f"failed: {exc}"
            return None, info
        sim.step(int(round(1.0 / sim.dt)))
        info["teacher"] = str(ta.judge(sim))
        return demo, info


def live_corrections(model, out_dir, seed: int, root: pathlib.Path, log=print):
    """The two contingencies of Ch. 5.4.1 met live: in configurations 9 (difficult angle) and 10
    (far away) of bags/table_assembly/configurations.yaml the model is replayed, interrupted at the
    contingency and corrected by the teacher (:func:`live_correction`); the corrections are written
    as bags to ``out_dir``. Returns (corrections, what happened per configuration)."""
    from lfd_data.bags import write_demonstration_bag
    from lfd_sim_bridge.scene import load_configurations

    _, configs = load_configurations(root / "bags" / TASK / "configurations.yaml")
    out, info = [], {}
    for group, i in CORRECTIONS.items():
        demo, what = live_correction(model, configs[i], f"ta_live_{group}", seed=seed * 1000 + 100 + i)
        info[group] = what
        log(f"  live correction, {group} (configuration {i + 1}): {what}")
        if demo is not None:
            write_demonstration_bag(pathlib.Path(out_dir) / demo.demo_id, demo)
            out.append(demo)
    return out, info


# -- learning -----------------------------------------------------------------------------------------

def default_bags(root: pathlib.Path) -> tuple[list[pathlib.Path], list[pathlib.Path]]:
    """(demonstration bags, correction bags) of bags/table_assembly and bags/table_assembly_corrections
    (correction bags: those whose demonstration is marked is_correction, in either folder)."""
    from lfd_data.bags import load_demonstrations

    bags = []
    for base in (root / "bags" / TASK, root / "bags" / f"{TASK}_corrections"):
        bags += sorted(p for p in base.iterdir() if (p / "metadata.yaml").is_file()) if base.is_dir() else []
    demos, corr = [], []
    for p in bags:
        (corr if load_demonstrations([p])[0].is_correction else demos).append(p)
    return demos, corr


def correction_contingencies(corrections, root: pathlib.Path) -> dict[str, str]:
    """{contingency: demo id} of the correction demonstrations that start in a correction
    configuration of bags/table_assembly/configurations.yaml (``CORRECTIONS``): the leg's position
    relative to the tabletop at the first step within 5 cm of the configuration's and its axis
    within 15 deg (a frame-free comparison: demonstrations are in the torso frame, configurations
    in the world's)."""
    import math

    from lfd_data.geometry import quat_to_matrix
    from lfd_sim_bridge.scene import load_configurations

    def axis_angle(q, yaw):   # the lying leg's axis (its z) in the table's plane, relative to the tabletop, mod 180 deg
        a = quat_to_matrix(np.asarray(q, float))[:, 2]
        return math.degrees(math.atan2(a[1], a[0]) - yaw) % 180.0

    _, configs = load_configurations(root / "bags" / TASK / "configurations.yaml")

    def rel(top_xy, yaw, leg_xy):
        c, s_ = math.cos(yaw), math.sin(yaw)
        d = np.asarray(leg_xy, float) - np.asarray(top_xy, float)
        return np.array([c * d[0] + s_ * d[1], -s_ * d[0] + c * d[1]])

    found = {}
    for d in corrections:
        top, leg = d.object_pose("tabletop", 0), d.object_pose("leg", 0)
        q = top[3:]
        yaw = 2.0 * math.atan2(q[2], q[3])
        here, turn = rel(top[:2], yaw, leg[:2]), axis_angle(leg[3:], yaw)
        for name, i in CORRECTIONS.items():
            c = configs[i]
            yaw_c = math.radians(float(c["tabletop"].get("yaw_deg", 0.0)))
            there = rel(c["tabletop"]["position"][:2], yaw_c, c["leg"]["position"][:2])
            dturn = abs(turn - axis_angle(c["leg"]["quaternion"], yaw_c))
            if float(np.linalg.norm(here - there)) <= 0.05 and min(dturn, 180.0 - dturn) <= 15.0:
                found.setdefault(name, d.demo_id)
    return found


def learn(demos, out_dir, *, seed: int, chains: int, iterations: int, jobs: int = 1, segmentation=None, log=print):
    """Algorithm 5 steps 1-4 on ``demos``; the model written to ``out_dir`` (with its FSA pictures)."""
    from lfd_executive.learning import LearningConfig, learn_task, write_model

    cfg = LearningConfig(chains=chains, iterations=iterations, seed=seed, jobs=jobs, segmentation=dict(segmentation or {}))
    t0 = time.perf_counter()
    model = learn_task(demos, cfg, task_name=TASK)
    write_model(model, out_dir, overwrite=True)
    log(f"learned {out_dir} from {len(demos)} demonstrations in {time.perf_counter() - t0:.0f} s: "
        f"{model.segmentation.num_motion_categories} motion categories, FSA {len(model.fsa_basic.nodes)} nodes, "
        f"split {len(model.fsa_split.nodes)}")
    return model


# -- Table 5.1 ----------------------------------------------------------------------------------------

THESIS = {"asm": (0, None), "fsa-basic": (0, None), "fsa-split": (7, 1.857), "fsa-ic": (9, 1.333)}


def summarise(trials: list[dict], columns: list[str], key: str) -> dict:
    """Per method: successes / trials run and the average number of assists in the successes."""
    out = {}
    for m in columns:
        rs = [t["methods"][m][key] for t in trials if m in t["methods"] and key in t["methods"][m]]
        wins = [r for r in rs if r["success"]]
        out[m] = {"successes": len(wins), "trials": len(rs),
                  "average_assists": (round(float(np.mean([r["assists"] for r in wins])), 3) if wins else None)}
    return out


def _cell(r: dict | None) -> str:
    if r is None:
        return "not run"
    return str(r["assists"]) if r["success"] else "Fail"


def table_markdown(trials: list[dict], columns: list[str], key: str, title: str) -> list[str]:
    lines = [f"### {title}", "", "| trial | group | " + " | ".join(c.upper() for c in columns) + " |",
             "|---|---|" + "---|" * len(columns)]
    for t in trials:
        lines.append(f"| {t['index']} | {t['group']} | " + " | ".join(_cell(t["methods"].get(c, {}).get(key)) for c in columns) + " |")
    s = summarise(trials, columns, key)
    lines.append("| **successes** | | " + " | ".join(f"{s[c]['successes']} / {s[c]['trials']}" for c in columns) + " |")
    lines.append("| **average assists (successes)** | | " + " | ".join(
        "-" if s[c]["average_assists"] is None else f"{s[c]['average_assists']:.3f}" for c in columns) + " |")
    lines.append("| thesis successes / 10 | | " + " | ".join(str(THESIS[c][0]) for c in columns) + " |")
    lines.append("| thesis average assists | | " + " | ".join(
        "-" if THESIS[c][1] is None else f"{THESIS[c][1]:.3f}" for c in columns) + " |")
    return lines + [""]


def write_report(out: pathlib.Path, info: dict, trials: list[dict], columns: list[str]) -> None:
    from lfd_data.atomic import write_json, write_text

    report = {**info, "columns": columns, "trials": trials,
              "summary_with_assists": summarise(trials, columns, "with_assists"),
              "summary_without_assists": summarise(trials, columns, "without_assists"),
              "thesis": {k: {"successes": v[0], "average_assists": v[1]} for k, v in THESIS.items()}}
    write_json(out / "report.json", report)
    lines = ["# lfd demo: table_assembly (thesis Table 5.1)", "",
             f"Seed {info['seed']}; learning {info['chains']} chains x {info['iterations']} iterations; "
             f"demonstrations: {', '.join(info['demonstrations'])}; corrections (FSA-IC): {', '.join(info['corrections']) or 'none'} "
             f"({info['corrections_source']}). Objects observed through {info['perception']}. "
             "Each cell: Fail, or the number of operator assists (moves of at most 5 cm) in a success.", ""]
    if any("with_assists" in r for t in trials for r in t["methods"].values()):
        lines += table_markdown(trials, columns, "with_assists", "With assists (the thesis' setting)")
    if any("without_assists" in r for t in trials for r in t["methods"].values()):
        lines += table_markdown(trials, columns, "without_assists", "Without assists")
    lines += ["## FSAs (Fig. 5.3, 5.4)", ""]
    for label, d in (("demonstrations only", "model"), ("demonstrations and corrections (FSA-IC)", "model_ic")):
        if (out / d / "fsa.png").exists():
            lines += [f"{label}: before splitting ![]({d}/fsa_basic.png), after splitting ![]({d}/fsa.png); "
                      f"segmentation ![]({d}/segmentation.png)", ""]
    lines += ["## Failures (the judge's reason, from ground truth)", ""]
    for t in trials:
        for m, per in t["methods"].items():
            for k, r in per.items():
                if not r["success"] and not r.get("same_as_with_assists"):
                    lines.append(f"- trial {t['index']} ({t['group']}), {m}, {k.replace('_', ' ')}: {r['verdict']}; "
                                 f"replay: {r['replay_message']}")
    lines += ["", "## Assists", ""]
    for t in trials:
        for m, per in t["methods"].items():
            r = per.get("with_assists")
            for mv in (r or {}).get("assist_moves", []):
                lines.append(f"- trial {t['index']}, {m}: moved the {mv['object']} {mv['distance_m'] * 100:.1f} cm ({mv['why']})")
    write_text(out / "report.md", "\n".join(lines) + "\n")


# -- lfd demo --task table_assembly -------------------------------------------------------------------

def parse_trials(text: str, n: int) -> list[int]:
    """'1,5-7' -> [1, 5, 6, 7] (1-based trial numbers, checked against n)."""
    if not text:
        return list(range(1, n + 1))
    out = []
    for part in text.split(","):
        a, _, b = part.strip().partition("-")
        try:
            lo, hi = int(a), int(b or a)
        except ValueError:
            raise DataError(f"--trials: {text!r} is not a list like 1,5-7") from None
        if not (1 <= lo <= hi <= n):
            raise DataError(f"--trials: {part!r} is outside 1..{n}")
        out += list(range(lo, hi + 1))
    return sorted(set(out))


def run(args) -> int:
    """``lfd demo --task table_assembly`` (module doc). Exit status 0 when every trial of the main
    method (FSA-IC with --compare-methods, else --method) succeeded, 3 when some did not."""
    from lfd_data.bags import load_demonstrations
    from lfd_data.checks import check_count, check_seed
    from lfd_sim_bridge.kinematics import Pr2Kinematics

    from lfd_executive.task_model import TaskModel

    root = pathlib.Path(__file__).resolve().parents[2]
    out = pathlib.Path(args.out).resolve()
    check_count(args.chains, "--chains", 1, 1000)
    check_count(args.iterations, "--iterations", 1, 1_000_000)
    check_seed(args.seed, "--seed", default_marker=None)
    trials = load_trials(args.configurations or NOVEL)
    wanted = parse_trials(getattr(args, "trials", "") or "", len(trials))
    trials = [t for t in trials if t["index"] in wanted]
    if args.compare_methods:
        columns = [c[0] for c in METHOD_COLUMNS]
    else:
        m = "fsa-split" if args.method == "fixed-order" else args.method
        columns = [m] if m in {c[0] for c in METHOD_COLUMNS} else ["fsa-split"]
    assists = getattr(args, "assists", "both")
    keys = {"on": ["with_assists"], "off": ["without_assists"], "both": ["with_assists", "without_assists"]}[assists]
    earlier = [n for n in ("report.json", "report.md", "model", "model_ic") if (out / n).exists()]
    if earlier and not args.overwrite and not args.model:
        raise DataError(f"{out} holds the results of an earlier run ({', '.join(earlier)}); choose another --out or add --overwrite")
    out.mkdir(parents=True, exist_ok=True)

    # demonstrations and corrections
    if args.bags:
        loaded = load_demonstrations(args.bags)
    else:
        demo_bags, corr_bags = default_bags(root)
        if not demo_bags:
            print(f"lfd demo: no bags in {root / 'bags' / TASK}; recording the teacher's demonstrations in-process "
                  f"into {out / 'demonstrations'}", flush=True)
            demo_bags = record_demonstration_set(out / "demonstrations", seed=0, log=lambda s: print("  " + s, flush=True))
            corr_bags = []
        loaded = load_demonstrations(demo_bags + corr_bags)
    demos = [d for d in loaded if not d.is_correction]
    corrections = [d for d in loaded if d.is_correction]
    need_ic = "fsa-ic" in columns
    recorded_here = []
    if need_ic and getattr(args, "corrections", "bags") != "live" and not args.model:
        covered = correction_contingencies(corrections, root)
        missing = [g for g in CORRECTIONS if g not in covered]
        if missing:
            # a contingency without a shipped correction bag (bags/README.md: the far-leg correction
            # failed in every bridge recording): the teacher's correction recorded in-process, the
            # same way (the nominal grasp first, then the correction from that state)
            print(f"lfd demo: no correction bag for {', '.join(missing)} (have: "
                  f"{', '.join(f'{g} {d}' for g, d in covered.items()) or 'none'}); recording the teacher's "
                  f"correction in-process into {out / 'corrections'}", flush=True)
            paths = record_demonstration_set(out / "corrections", seed=args.seed, corrections=True,
                                             only=[CORRECTIONS[g] for g in missing], log=lambda s: print("  " + s, flush=True))
            more = load_demonstrations(paths)
            corrections += more
            recorded_here = [d.demo_id for d in more]
    if need_ic and not corrections and getattr(args, "corrections", "bags") != "live":
        raise DataError("FSA-IC needs correction demonstrations (is_correction) among the bags; none found")
    print(f"lfd demo: table_assembly, seed {args.seed}, {len(demos)} demonstrations, {len(corrections)} corrections, "
          f"methods {', '.join(columns)}, trials {', '.join(str(t['index']) for t in trials)}, assists {assists}", flush=True)

    models, live_info = {}, None
    if args.model:
        models["model"] = TaskModel.load(args.model)
        if need_ic:
            models["model_ic"] = TaskModel.load(pathlib.Path(args.model).parent / "model_ic")
    else:
        seg = parse_settings(args.segmentation) if getattr(args, "segmentation", None) else {}
        if any(c != "fsa-ic" for c in columns):
            models["model"] = learn(demos, out / "model", seed=args.seed, chains=args.chains, iterations=args.iterations,
                                    segmentation=seg, log=lambda s: print("  " + s, flush=True))
        if need_ic and getattr(args, "corrections", "bags") == "live":
            corrections, live_info = live_corrections(models["model"], out / "corrections", seed=args.seed, root=root)
            if not corrections:
                raise DataError("live corrections: no contingency arose in the correction configurations; nothing to relearn with")
        if need_ic:
            models["model_ic"] = learn(demos + corrections, out / "model_ic", seed=args.seed, chains=args.chains,
                                       iterations=args.iterations, segmentation=seg, log=lambda s: print("  " + s, flush=True))

    kin = Pr2Kinematics()
    info = {"task": TASK, "seed": args.seed, "chains": args.chains, "iterations": args.iterations,
            "demonstrations": [d.demo_id for d in demos], "corrections": [d.demo_id for d in corrections],
            "corrections_source": ("live: interrupt, the teacher's correction, relearn" if live_info is not None else
                                   "correction bags" + (f" and, recorded in-process by the teacher, {', '.join(recorded_here)}"
                                                        if recorded_here else "")),
            "live_corrections": live_info, "perception": PERCEPTION,
            "configurations": str(args.configurations or NOVEL)}
    for t in trials:
        t["methods"] = {}
    for t in trials:
        for col, method, which in METHOD_COLUMNS:
            if col not in columns:
                continue
            per = t["methods"].setdefault(col, {})
            for key in keys:
                if key == "without_assists" and "with_assists" in per and per["with_assists"]["assists"] == 0:
                    # the operator did nothing in that replay: without assists it is the same replay
                    per[key] = {**per["with_assists"], "same_as_with_assists": True}
                    continue
                r = run_trial(models[which], method, t["configuration"], assists=(key == "with_assists"),
                              seed=args.seed * 1000 + t["index"], kinematics=kin, timeout=max(args.timeout, 900.0))
                per[key] = r
                print(f"  trial {t['index']:2d} ({t['group']}) {col:9s} {key.replace('_', ' '):15s}: "
                      f"{'success' if r['success'] else 'FAIL'}, {r['assists']} assists; {r['verdict']} "
                      f"[{len(r['primitives'])} primitives, {r['wall_s']:.0f} s]", flush=True)
            write_report(out, info, trials, columns)
    write_report(out, info, trials, columns)
    main = columns[-1]
    s = summarise(trials, columns, keys[0])
    print(f"lfd demo: report in {out / 'report.md'}; " + "; ".join(
        f"{c}: {s[c]['successes']}/{s[c]['trials']}" for c in columns), flush=True)
    return 0 if s[main]["successes"] == s[main]["trials"] else 3


def parse_settings(items):
    from lfd_segmentation.config import parse_settings as ps

    return ps(items)
