"""In-process replay on the PyBullet PR2, without DDS: for tests, benchmarks and method comparisons.

``SimRobot`` implements the Robot interface of :mod:`lfd_executive.replay` directly on a
:class:`lfd_sim_bridge.sim.Pr2Sim`, with the same conversions the executive node uses over DDS
(:func:`~lfd_executive.replay.observation_from_joints`, :func:`~lfd_executive.replay.joint_plan`).
Object poses come from the head camera's fiducial detections (as on the robot) or, optionally,
from the simulator's ground truth. ``teacher_demonstration`` records a scripted teacher
demonstration in-process with the recorder's own processing (lfd_sim_bridge.recording).
"""
from __future__ import annotations

import threading

import numpy as np

from lfd_data import DataError, Demonstration, Observation

from lfd_executive.replay import joint_plan, observation_from_joints


def _joint_state(sim) -> tuple[list[str], np.ndarray]:
    """The bridge's /joint_states content: the sim's joints plus the gripper openings."""
    from lfd_sim_bridge.recording import GRIPPER_JOINTS

    return (list(sim.joint_names) + list(GRIPPER_JOINTS),
            np.r_[sim.joint_positions(), sim.gripper_opening(0), sim.gripper_opening(1)])


class SimRobot:
    """The replay Robot on an in-process simulator."""

    def __init__(self, sim, kinematics, object_ids, use_fiducials: bool = True) -> None:
        self.sim, self.kinematics, self.object_ids = sim, kinematics, list(object_ids)
        self.use_fiducials = use_fiducials
        self._detector = None
        self._last: dict[str, np.ndarray] = {}

    def _object_poses(self) -> list[np.ndarray]:
        if self.use_fiducials:
            from lfd_sim_bridge.fiducials import DEFAULT_MAX_REPROJECTION_ERROR, FiducialDetector

            rgb, K, cam = self.sim.render_head_camera()
            if self._detector is None:   # as the bridge detects (its reprojection limit, the support constraint)
                self._detector = FiducialDetector.for_scene(self.sim.scene, K,
                                                            max_reprojection_error=DEFAULT_MAX_REPROJECTION_ERROR)
            for det in self._detector.detect(rgb, cam, torso_in_world=self.sim.torso_pose_world()):
                self._last[det.object_id] = np.asarray(det.pose, float)
        else:
            self._last.update(self.sim.object_poses())
        missing = [o for o in self.object_ids if o not in self._last]
        if missing:
            raise DataError(f"task objects missing from view: {missing} (no fiducial detection)")
        return [self._last[o] for o in self.object_ids]

    def observe(self) -> Observation:
        names, q = _joint_state(self.sim)
        return observation_from_joints(self.kinematics, names, q, self.object_ids, self._object_poses())

    def execute_plan(self, arm: int, plan, cancel: threading.Event | None) -> tuple[bool, str]:
        jp = joint_plan(self.kinematics, arm, plan, self.sim.arm_positions(arm))
        done = self.sim.execute(arm, jp.times, jp.positions, jp.grippers, stop_event=cancel, settle=0.3)
        return (True, "") if done else (False, "interrupted")

    def stop(self) -> None:
        self.sim.hold()


def teacher_demonstration(sim, task: str, demo_id: str, seed: int, variant: str = "", kinematics=None,
                          use_fiducials: bool = False, joint_rate_hz: float = 50.0) -> tuple[Demonstration, list]:
    """Let the scripted teacher demonstrate ``task`` from the sim's current state and record it
    like demo_recorder_node does (joint states at ``joint_rate_hz``, objects, 10 Hz processing).

    Returns the demonstration and the teacher's ground-truth steps [(name, t_start, t_end)] in
    the demonstration's time (seconds from its first step).
    """
    from lfd_sim_bridge import recording as rec
    from lfd_sim_bridge.teacher import scripted_demonstration

    if kinematics is None:
        from lfd_sim_bridge.kinematics import Pr2Kinematics

        kinematics = Pr2Kinematics()
    motions = scripted_demonstration(task, sim, np.random.default_rng(seed), variant=variant, kinematics=kinematics)
    joints, fiducials, arms = rec.JointLog(), rec.FiducialLog(), rec.ArmLog()
    robot = SimRobot(sim, kinematics, [o.id for o in sim.scene.objects], use_fiducials=use_fiducials)
    every = max(1, int(round(1.0 / (sim.dt * joint_rate_hz))))
    object_every = every * 10
    markers = {o.id: (o.marker.id if o.marker is not None else -1) for o in sim.scene.objects}
    count = [0]

    def log(s) -> None:
        t = int(round(s.time * 1e9))
        if count[0] % every == 0:
            joints.append(t, *_joint_state(s))
        if count[0] % object_every == 0:
            try:
                poses = robot._object_poses()
            except DataError:
                poses = None
            if poses is not None:
                for oid, p in zip(robot.object_ids, poses):
                    fiducials.append(t, oid, markers[oid], p)
        count[0] += 1

    start_ns = int(round(sim.time * 1e9))
    log(sim)
    for m in motions:
        sim.execute(m.arm, m.times, m.q, m.gripper, on_step=log)
    end_ns = int(round(sim.time * 1e9))
    rk = rec.RecorderKinematics(arm_joint_names=[kinematics.arm_joint_names(0), kinematics.arm_joint_names(1)],
                                fk=kinematics.fk, gripper_joint_names=rec.GRIPPER_JOINTS)
    demo = rec.build_demonstration(demo_id, task, joints, fiducials, arms, rk, start_ns=start_ns, end_ns=end_ns,
                                   object_ids=robot.object_ids, initial_arm=motions[0].arm)
    steps = [s for m in motions for s in m.steps]
    return demo, steps


def teacher_segmentation(demos, steps_per_demo, step_labels: dict):
    """A segmentation from the teacher's own steps (a known answer for tests): every step of a
    demonstration gets the label of the teacher step it falls in (``step_labels``: step name ->
    motion category), steps between two teacher steps the previous label."""
    from lfd_data import DemoLabels, Segmentation, segments_from_labels

    entries, used = [], set()
    for demo, steps in zip(demos, steps_per_demo):
        lab = np.full(demo.num_steps, -1)
        for name, t0, t1 in steps:
            lab[(demo.times >= t0 - 1e-9) & (demo.times <= t1 + 1e-9)] = step_labels[name]
        for t in range(demo.num_steps):
            lab[t] = lab[t] if lab[t] >= 0 else lab[t - 1] if t else 0
        used.update(lab.tolist())
        arm = int(demo.active_arm[0])
        entries.append(DemoLabels(demo.demo_id, arm, lab, segments_from_labels(lab, demo.demo_id, arm)))
    return Segmentation(entries, len(used), 0.0, 0)
