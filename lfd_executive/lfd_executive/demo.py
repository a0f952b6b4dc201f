"""``lfd demo``: the main job, on the built-in simulated default.

Brings the graph up as separate processes over DDS (sim_bridge_node, demo_recorder_node,
dmp_planner_node, segmentation_node, frame_detection_node, fsa_node, learning_node,
executive_node), learns the task from the shipped bags through the learning node, which composes
the stage nodes (segmentation -> frames -> DMPs -> FSA), then replays it in novel
configurations (thesis Fig. 4.1, bottom row), judges every trial physically from the simulator's
ground truth, and writes ``report.md`` (figures + trial table) and ``report.json``.

- pick-and-place success: the red block rests on the green block at the end (its bottom face on
  the green top within 1.5 cm, its centre over the green top face, the gripper released it);
- whiteboard success: an X drawn inside the "robot" checkbox and in no other checkbox
  (the marker tip's contacts with the board, from the simulator).

The default sequencer is the one the thesis used for these two tasks (Ch. 4.5: Algorithm 4, the
segment order of the demonstration nearest the current configuration, among those with a
coordinate frame for every segment); ``--method fsa-split|fsa-basic|asm`` replays with the FSA of
Ch. 5 (what the executive node does by default) or the associative-skill-memory baseline instead.

Configurations out of the robot's reach are reported as ``unreachable`` (not counted as
successes, not hidden). The seed is reported; the same seed gives the same learned model. Exit
status: 0 when every trial succeeded, 3 when some did not, 1 on an error before the trials.
"""
from __future__ import annotations

import argparse
import os
import pathlib
import random
import shutil
import sys
import time

import numpy as np

from lfd_data import DataError
from lfd_data.dds import use_lfd_profiles
from lfd_data.atomic import write_json, write_text

from lfd_segmentation.config import parse_settings

from lfd_executive.replay import METHODS

ROOT = pathlib.Path(os.environ.get("LFD_ROOT") or pathlib.Path(__file__).resolve().parents[2])
DATA = pathlib.Path(__file__).resolve().parent / "data"
TASKS = {
    "pick_and_place": {"bags": "bags/pick_and_place", "scene": "pick_and_place", "configurations": DATA / "pick_and_place_novel.yaml"},
    # ground_truth_hz 10 (default: the fiducial rate, 5 Hz): the trials are judged on /fiducials/ground_truth,
    # and a pen stroke of the X (about 1 s on the board) then has about 10 samples instead of 5.
    # The fiducials the robot sees (ArUco detection on rendered images) stay at their 5 Hz.
    # segmentation: the BP-AR-HMM defaults, as for every task (issue 11). The X's segment starts while the
    # carry to the board still moves (9-10 mm per step): its DMP is learned from the sample before its
    # first label (learning.model_from_segmentation; a VAR(1) label explains the step into its sample) and
    # planned with the exemplar's start velocity (replay.py, "Start state"). The same cut makes
    # pick-and-place's carry start while the grasp still closes, which is why the gripper's start rate is
    # planned too (DmpParameters.demo_start_gripper_velocity): from rest it opened 4.9 mm and the block fell.
    # Before (cut at the first label, planned from rest) the first pen-down fell 2.5-3 mm short of the
    # board: 0 / 3, which a whiteboard-only MNIW setting (k_precision=100 resample_k_precision=false
    # nu_offset=2) had hidden at seeds 0 and 2 only. Measured with the defaults (lfd demo, 10 x 1000): 3 / 3 at
    # seeds 0, 1 and 2; pick-and-place 5 / 5 at seeds 0, 1 and 2 (bags/README.md).
    "whiteboard": {"bags": "bags/whiteboard", "scene": "whiteboard", "configurations": DATA / "whiteboard_novel.yaml",
                   "bridge": {"ground_truth_hz": 10.0}},
    # thesis Table 5.1 (Ch. 5.4): learned, replayed and judged in-process by lfd_executive.table_assembly_eval
    "table_assembly": {"bags": "bags/table_assembly", "scene": "table_assembly",
                       "configurations": DATA / "table_assembly_novel.yaml"},
}


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", default="demo_out", help="output directory (report, model, logs); default demo_out")
    p.add_argument("--task", choices=sorted(TASKS), default="pick_and_place")
    p.add_argument("--method", default="fixed-order", choices=METHODS + ("fsa-ic",),
                   help="sequencing method: default fixed-order, thesis Algorithm 4, the method of its pick-and-place "
                        "and whiteboard experiments (Ch. 4.5); the FSA methods of Ch. 5 and the ASM baseline for comparison; "
                        "fsa-ic (table_assembly only): FSA-split on the model relearned with the interactive corrections")
    p.add_argument("--compare-methods", action="store_true",
                   help="also replay every other sequencing method on the same trials (thesis Table 5.1 style comparison)")
    p.add_argument("--configurations", metavar="FILE.yaml", help="trial configurations (scene format); default: 5 novel ones")
    p.add_argument("--bags", nargs="+", help="demonstration bags to learn from (default: the shipped ones of the task)")
    p.add_argument("--model", help="replay an existing model directory instead of learning")
    p.add_argument("--library", metavar="SEG_OR_MODEL",
                   help="thesis Exp. 2 (Ch. 4.5.2): learn from the new demonstration(s) of --bags and a skill library made "
                        "from one pre-segmented demonstration of this segmentation JSON / model directory")
    p.add_argument("--library-demo", metavar="ID", help="the library's demonstration (default: the first of --library)")
    p.add_argument("--seed", type=int, default=0, help="master seed of learning (reported)")
    p.add_argument("--chains", type=int, default=10)
    p.add_argument("--segmentation", action="append", default=[], metavar="NAME=VALUE",
                   help="a BP-AR-HMM model setting for learning, repeatable (as lfd learn's); default: the same defaults for every task")
    p.add_argument("--iterations", type=int, default=1000)
    p.add_argument("--timeout", type=float, default=180.0, help="seconds per trial")
    p.add_argument("--gui", action="store_true", help="show the PyBullet GUI")
    p.add_argument("--overwrite", action="store_true", help="replace the report and model of an earlier run in --out")
    p.add_argument("--trials", default="", metavar="LIST",
                   help="table_assembly: the trials to run, e.g. 1,5-7 (default all 10)")
    p.add_argument("--assists", choices=("both", "on", "off"), default="both",
                   help="table_assembly: replay with the simulated operator's assists, without, or both (default)")
    p.add_argument("--corrections", choices=("bags", "live"), default="bags",
                   help="table_assembly: FSA-IC's corrections from the shipped correction bags (default) or live "
                        "(replay, interrupt at the contingency, the teacher's correction, relearn)")


class Graph:
    """The node processes of one run, and an rclpy node of this process to talk to them."""

    def __init__(self, out: pathlib.Path, scene: str, gui: bool, bridge: dict | None = None,
                 learning: dict | None = None) -> None:
        import rclpy

        from lfd_executive.processes import NodeProcess

        os.environ.setdefault("ROS_DOMAIN_ID", str(random.SystemRandom().randrange(110, 200)))
        os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        self.log_dir = out / "logs"
        use_lfd_profiles()   # this process and the node processes it starts (lfd_data.dds)
        rclpy.init()
        self.node = rclpy.create_node("lfd_demo")
        start = lambda pkg, exe, **params: NodeProcess(pkg, exe, parameters=params, log_dir=self.log_dir, cwd=str(out))  # noqa: E731
        self.procs = [
            start("lfd_sim_bridge", "sim_bridge_node", scene=scene, gui=gui, **(bridge or {})),
            start("lfd_sim_bridge", "demo_recorder_node", bag_dir=str(out / "corrections")),
            start("lfd_executive", "dmp_planner_node"),
            # the stage nodes learning_node composes over DDS (with dmp_planner_node)
            start("lfd_segmentation", "segmentation_node"),
            start("lfd_frames", "frame_detection_node"),
            start("lfd_fsa", "fsa_node"),
            start("lfd_executive", "learning_node", **(learning or {})),
            start("lfd_executive", "executive_node", corrections_dir=str(out / "corrections")),
        ]
        waits = {
            "sim_bridge_node": dict(services=["/lfd/reset_scene", "/lfd/stop"], actions=["/lfd/execute_trajectory"]),
            "demo_recorder_node": dict(services=["/lfd/start_recording"]),
            "dmp_planner_node": dict(services=["/lfd/plan_dmp", "/lfd/learn_dmp"]),
            "segmentation_node": dict(actions=["/lfd/segment"]),
            "frame_detection_node": dict(services=["/lfd/detect_frames"]),
            "fsa_node": dict(services=["/lfd/build_fsa"]),
            "learning_node": dict(services=["/lfd/learn_task"]),
            "executive_node": dict(services=["/lfd/replay", "/lfd/interrupt"]),
        }
        for p in self.procs:
            p.wait_for(self.node, timeout=90.0, **waits[p.executable])

    def call(self, srv_type, name: str, request, timeout: float):
        from lfd_executive.processes import call_service

        client = self.node.create_client(srv_type, name)
        try:
            return call_service(self.node, client, request, timeout=timeout)
        finally:
            self.node.destroy_client(client)

    def close(self) -> None:
        import rclpy

        for p in reversed(self.procs):
            p.stop()
        self.node.destroy_node()
        rclpy.try_shutdown()


class GroundTruth:
    """The simulator's ground-truth object poses (/fiducials/ground_truth), for judging trials.

    While ``trace`` is a list (``start_trace()``), every message is appended to it as
    (sim time of its stamp, {object_id: pose}): the whiteboard judge needs the pen's path.
    """

    def __init__(self, node) -> None:
        from lfd_msgs.msg import ObjectPoseArray

        from lfd_data.conversions import pose_from_msg

        self.poses: dict[str, np.ndarray] = {}
        self.stamp = 0.0
        self.trace: list | None = None
        self._sub = node.create_subscription(ObjectPoseArray, "/fiducials/ground_truth", self._on_msg, 1000)
        self._pose_from_msg = pose_from_msg

    def _on_msg(self, msg) -> None:
        self.poses = {o.object_id: self._pose_from_msg(o.pose.pose) for o in msg.objects}
        self.stamp = time.monotonic()
        if self.trace is not None:
            self.trace.append((msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec, self.poses))

    def start_trace(self) -> None:
        self.trace = []

    def stop_trace(self) -> list:
        trace, self.trace = self.trace or [], None
        return trace

    def fresh(self, node, settle: float = 1.0) -> dict[str, np.ndarray]:
        import rclpy

        t0 = time.monotonic()
        while time.monotonic() - t0 < settle or self.stamp < t0:
            rclpy.spin_once(node, timeout_sec=0.05)
            if time.monotonic() - t0 > settle + 10:
                raise DataError("no ground truth from the simulator (/fiducials/ground_truth)")
        return dict(self.poses)


def ground_truth_in_world(scene, kinematics, poses: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The simulator's ground-truth poses as the bridge publishes them (/fiducials/ground_truth:
    torso frame) in the scene's world frame, where the judges' table and scene poses are."""
    from lfd_data.geometry import pose_compose

    torso = pose_compose(scene.robot.base, kinematics.torso_pose_in_base(scene.robot.torso_lift))
    return {k: pose_compose(torso, np.asarray(p, float)) for k, p in poses.items()}


def judge_pick_and_place(scene, poses: dict[str, np.ndarray]) -> tuple[bool, str]:
    """Red block resting on the green block: bottom on the top face (<= 1.5 cm), centre over it,
    and the green block standing upright on the table (not knocked over, not pushed off it)."""
    from lfd_data.geometry import point_in_frame, quat_to_matrix

    red, green = scene.object("red_block"), scene.object("green_block")
    if "red_block" not in poses or "green_block" not in poses:
        return False, "ground truth lacks a block"
    g = np.asarray(poses["green_block"], float)
    table = scene.table
    lo = np.asarray(table.position) - np.asarray(table.size[:2]) / 2
    hi = np.asarray(table.position) + np.asarray(table.size[:2]) / 2
    if not (np.all(lo <= g[:2]) and np.all(g[:2] <= hi)) or abs(g[2] - green.half_height - table.height) > 0.01:
        return False, f"green block is not on the table: at ({g[0]:.3f}, {g[1]:.3f}, {g[2]:.3f}) m"
    tilt = float(np.degrees(np.arccos(np.clip(quat_to_matrix(g[3:])[2, 2], -1.0, 1.0))))
    if tilt > 10.0:
        return False, f"green block knocked over: tilted {tilt:.0f} deg"
    rel = point_in_frame(poses["green_block"], poses["red_block"][:3])
    gap = rel[2] - green.half_height - red.half_height
    inside = bool(np.all(np.abs(rel[:2]) <= green.half_extents[:2]))
    ok = inside and abs(gap) <= 0.015
    return ok, (f"red block {'on' if ok else 'not on'} the green block: offset ({100 * rel[0]:.1f}, {100 * rel[1]:.1f}) cm "
                f"from its centre, {100 * gap:.1f} cm above its top")


def reachable(task: str, scene, kinematics) -> tuple[bool, str]:
    """Can the robot do the task in this configuration at all?

    The scripted teacher plans the task's waypoints (pre-grasp, grasp, lift, place, ...) for this
    configuration and checks every one with IK; if it cannot, neither a demonstration nor a replay
    can, and the configuration is reported as out of reach.
    """
    from lfd_sim_bridge.teacher import TeacherError, scripted_demonstration

    try:
        scripted_demonstration(task, scene, np.random.default_rng(0), kinematics=kinematics)
    except TeacherError as exc:
        return False, str(exc)
    return True, ""


def run_trial(graph, truth, args, model_dir, base_scene, config: dict, number: int, method: str, kinematics) -> dict:
    """One trial: reset the scene to ``config``, replay with ``method`` over DDS, judge it physically."""
    from lfd_msgs.msg import SceneObject
    from lfd_msgs.srv import Replay, ResetScene

    from lfd_data.conversions import pose_to_msg

    scene = base_scene.with_object_poses(config)
    label = ", ".join(f"{k} ({v['position'][0]:.2f}, {v['position'][1]:.2f})" if isinstance(v, dict) else k
                      for k, v in config.items())
    trial = {"configuration": number, "label": label, "method": method,
             "objects": {k: _jsonable(v) for k, v in config.items()}}
    ok_reach, why = reachable(args.task, scene, kinematics)
    if not ok_reach:
        trial.update(success=False, status="unreachable", detail=why, primitives=[], duration_s=0.0)
        return trial
    objects = [SceneObject(object_id=o.id, pose=pose_to_msg(o.pose)) for o in scene.objects if o.id in config]
    reset = graph.call(ResetScene, "/lfd/reset_scene", ResetScene.Request(scene="", objects=objects), timeout=60)
    if not reset.success:
        trial.update(success=False, status="error", detail=f"reset failed: {reset.message}", primitives=[], duration_s=0.0)
        return trial
    t0 = time.monotonic()
    truth.start_trace()
    res = graph.call(Replay, "/lfd/replay", Replay.Request(model_dir=str(model_dir), method=method,
                                                           timeout=args.timeout), timeout=args.timeout + 60)
    poses = truth.fresh(graph.node, settle=1.0)
    trace = truth.stop_trace()
    if args.task == "whiteboard":
        from lfd_executive.whiteboard import judge_whiteboard

        judged, detail = judge_whiteboard(scene, trace)
        detail += f" [{len(trace)} ground-truth samples]"
    else:
        judged, detail = judge_pick_and_place(scene, ground_truth_in_world(scene, kinematics, poses))
    success = bool(res.success and judged)
    trial.update(success=success, status="success" if success else "failure",
                 detail=(detail if res.success else f"replay: {res.message}; {detail}"),
                 duration_s=round(time.monotonic() - t0, 1),
                 primitives=[{"node": p.node, "exemplar": p.exemplar, "frame": p.coordinate_frame,
                              "success": p.success, "detail": p.detail} for p in res.executed])
    return trial


def check_arguments(args: argparse.Namespace, out: pathlib.Path) -> None:
    """The rule of every lfd command, applied before the graph starts: the output folder can be
    written and holds no earlier report or model unless ``--overwrite``; the numbers are in range.
    Raises :class:`DataError` (one line)."""
    from lfd_data.atomic import check_output_dir
    from lfd_data.checks import check_count, check_number, check_seed

    check_count(args.chains, "--chains", 1, 1000)
    check_count(args.iterations, "--iterations", 1, 1_000_000)
    check_seed(args.seed, "--seed", default_marker=None)
    check_number(args.timeout, "--timeout (s)", minimum=0.0, strict_minimum=True)
    if args.method == "fsa-ic":     # the table assembly's (thesis Table 5.1), run by table_assembly_eval
        raise DataError(f"--method fsa-ic is the table assembly's (--task table_assembly), not {args.task}'s")
    check_output_dir(out, overwrite=True, what="output folder")
    earlier = [n for n in ("report.json", "report.md", "model") if (out / n).exists()]
    if earlier and not args.overwrite:
        raise DataError(f"{out} holds the results of an earlier run ({', '.join(earlier)}); "
                        f"choose another --out or add --overwrite")
    if args.model and not (pathlib.Path(args.model) / "model.json").is_file():
        raise DataError(f"--model {args.model} holds no model (no model.json)")


def run(args: argparse.Namespace) -> int:
    from lfd_msgs.srv import LearnTask

    from lfd_sim_bridge.kinematics import Pr2Kinematics
    from lfd_sim_bridge.scene import load_configurations, load_scene

    if args.task == "table_assembly":
        from lfd_executive.table_assembly_eval import run as run_table_assembly

        try:
            return run_table_assembly(args)
        except DataError as exc:
            print(f"lfd demo: {exc}", file=sys.stderr)
            return 1
    task = TASKS[args.task]
    out = pathlib.Path(args.out).resolve()
    t_start = time.monotonic()
    try:
        check_arguments(args, out)   # before anything runs: outputs writable, numbers in range
        scene_name, configurations = load_configurations(args.configurations or task["configurations"])
        base_scene = load_scene(scene_name or task["scene"])
        settings = parse_settings(args.segmentation)   # the same BP-AR-HMM defaults for every task
        out.mkdir(parents=True, exist_ok=True)
    except DataError as exc:
        print(f"lfd demo: {exc}", file=sys.stderr)
        return 1
    library_report = None
    if args.library:   # thesis Exp. 2: learned here (in-process), replayed over DDS as --model is
        from lfd_executive.library_experiment import run_library_learning

        try:
            model_path, library_message, library_report = run_library_learning(args, out, settings, ROOT / task["bags"])
        except DataError as exc:
            print(f"lfd demo: {exc}", file=sys.stderr)
            return 1
        args.model = str(model_path)
    print(f"lfd demo: task {args.task}, method {args.method}, seed {args.seed}, {len(configurations)} configurations; "
          f"output {out}", flush=True)
    graph = Graph(out, base_scene.name, args.gui, task.get("bridge"), learning=settings)
    try:
        # -- learn ----------------------------------------------------------------------------
        if args.model:
            model_dir = pathlib.Path(args.model).resolve()
            learn_message = library_message if library_report else f"replaying the existing model {model_dir}"
        else:
            model_dir = out / "model"
            bags = [str(pathlib.Path(b).resolve()) for b in (args.bags or [ROOT / task["bags"]])]
            print(f"learning from {', '.join(bags)} ({args.chains} chains x {args.iterations} iterations"
                  + "".join(f", {k}={v}" for k, v in settings.items()) + ") ...", flush=True)
            t0 = time.monotonic()
            res = graph.call(LearnTask, "/lfd/learn_task", LearnTask.Request(
                bag_paths=bags, model_dir=str(model_dir), overwrite=True, chains=args.chains,
                iterations=args.iterations, seed=args.seed), timeout=1800)
            if not res.success:
                print(f"lfd demo: learning failed: {res.message}", file=sys.stderr)
                return 1
            learn_message = (f"learned in {time.monotonic() - t0:.1f} s: {res.segmentation.num_motion_categories} motion "
                             f"categories, FSA with {len(res.fsa.nodes)} nodes ({len(res.fsa.splits)} semantic splits)")
        print(learn_message, flush=True)

        # -- replay in each configuration -----------------------------------------------------
        kinematics = Pr2Kinematics()
        truth = GroundTruth(graph.node)
        trials = []
        for i, config in enumerate(configurations, 1):
            trial = run_trial(graph, truth, args, model_dir, base_scene, config, i, args.method, kinematics)
            trials.append(trial)
            if trial["status"] == "unreachable":
                print(f"trial {i}: UNREACHABLE - {trial['detail']}", flush=True)
            else:
                print(f"trial {i} ({trial['label']}): {trial['status'].upper()} - {trial['detail']} "
                      f"[{len(trial['primitives'])} primitives, {trial['duration_s']} s]", flush=True)
        # -- the other sequencing methods on the same trials (--compare-methods) ----------------
        comparison = {}
        if args.compare_methods:
            comparison[args.method] = [t["success"] for t in trials]
            for method in [m for m in METHODS if m != args.method]:
                results = []
                for i, config in enumerate(configurations, 1):
                    if trials[i - 1]["status"] == "unreachable":
                        results.append(False)
                        continue
                    t = run_trial(graph, truth, args, model_dir, base_scene, config, i, method, kinematics)
                    results.append(t["success"])
                    print(f"  {method}, trial {i}: {t['status'].upper()} - {t['detail']}", flush=True)
                comparison[method] = results
    finally:
        graph.close()
    report = write_report(out, args, model_dir, trials, learn_message, time.monotonic() - t_start,
                          settings=settings if not args.model or library_report else {}, comparison=comparison,
                          library=library_report)
    print(f"\n{report['successes']} / {report['trials_total']} trials succeeded "
          f"({sum(t['status'] == 'unreachable' for t in trials)} unreachable) in {report['wall_time_s']:.0f} s")
    print(f"report: {out / 'report.md'} and {out / 'report.json'}")
    return 0 if report["successes"] == report["trials_total"] else 3


def _jsonable(v):
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, dict):
        return {k: _jsonable(x) for k, x in v.items()}
    return v


def write_report(out: pathlib.Path, args, model_dir: pathlib.Path, trials: list[dict], learn_message: str,
                 wall: float, settings: dict | None = None, comparison: dict | None = None,
                 library: dict | None = None) -> dict:
    figures = {}
    for name, title in (("segmentation.png", "Segmentation (thesis Fig. 4.4 style)"),
                        ("fsa_basic.png", "FSA before semantic splitting (Fig. 5.3a style)"),
                        ("fsa.png", "FSA after semantic splitting (Fig. 5.3b style)")):
        src = model_dir / name
        if src.exists():
            if model_dir.parent != out or model_dir.name != "model":
                shutil.copy(src, out / name)
                figures[title] = name
            else:
                figures[title] = f"model/{name}"
    from lfd_executive.evaluation import demo_scores

    scores, score_lines = demo_scores(model_dir, trials)   # sharing, Hamming to the teacher, frames: cluster or tie
    report = {
        "task": args.task, "method": args.method, "seed": args.seed, "chains": args.chains, "iterations": args.iterations,
        "segmentation_settings": dict(settings or {}), "model_dir": str(model_dir), "learning": learn_message,
        "trials": trials, "successes": sum(1 for t in trials if t["success"]), "trials_total": len(trials),
        "unreachable": sum(1 for t in trials if t["status"] == "unreachable"), "wall_time_s": round(wall, 1),
    }
    if comparison:
        report["comparison"] = {m: {"successes": int(sum(r)), "trials": [bool(x) for x in r]} for m, r in comparison.items()}
    report["segmentation_scores"] = scores
    if library:
        report["library_experiment"] = library
    write_json(out / "report.json", report, indent=1)   # atomic (lfd_data.atomic)
    lines = [f"# lfd demo: {args.task}", "",
             f"- method: **{args.method}**, seed {args.seed}, {args.chains} chains x {args.iterations} iterations"
             + "".join(f", {k}={v}" for k, v in (settings or {}).items()),
             f"- {learn_message}",
             f"- **{report['successes']} / {report['trials_total']} trials succeeded** "
             f"({report['unreachable']} unreachable), wall time {wall:.0f} s", "",
             "| trial | objects | result | detail | primitives (node / frame, decided by a cluster or a tie-break) |",
             "|---|---|---|---|---|"]
    for t in trials:
        objs = "; ".join(f"{k}: {v.get('position') if isinstance(v, dict) else v}" for k, v in t["objects"].items())
        prims = ", ".join(f"{p['node']}/{p['frame']} ({p.get('frame_decided_by', '?')})" for p in t["primitives"])
        lines.append(f"| {t['configuration']} | {objs} | {t['status']} | {t['detail']} | {prims} |")
    lines.append("")
    if comparison:
        lines += ["## Sequencing methods on the same trials", "",
                  "| method | " + " | ".join(f"trial {t['configuration']}" for t in trials) + " | successes |",
                  "|---|" + "---|" * (len(trials) + 1)]
        for m, r in comparison.items():
            lines.append(f"| {m} | " + " | ".join("success" if x else "failure" for x in r) + f" | {sum(r)} / {len(r)} |")
        lines.append("")
    if library:
        from lfd_executive.library_experiment import report_lines

        lines += report_lines(library)
    lines += score_lines
    for title, path in figures.items():
        lines += [f"## {title}", "", f"![{title}]({path})", ""]
    write_text(out / "report.md", "\n".join(lines))
    return report
