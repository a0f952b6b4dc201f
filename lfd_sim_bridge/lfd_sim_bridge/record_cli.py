"""``lfd record``: record teacher demonstrations with the simulated PR2 into bags.

Brings the graph up as separate processes, exactly as ``ros2 run`` would: ``sim_bridge_node``
(scene of the task, ``--seed``, ``--real-time-factor``, fiducials from ArUco detection unless
``--ground-truth-fiducials``) and ``demo_recorder_node`` (bags under ``--out``), then drives them
over DDS, for each configuration (and ``--repeat`` times):

    /lfd/reset_scene (the configuration's object poses) -> wait until every task object is seen
    -> /lfd/start_recording -> /lfd/run_teacher (task, variant, speed, seed) -> /lfd/stop_recording

One bag per demonstration, ``<out>/<prefix>_<NN>``, and beside its messages the teacher's own steps
(``teacher_phases.yaml``, from the bridge's ``/lfd/teacher_phases``; :mod:`lfd_data.phases`): ground
truth for scoring a segmentation, never read by learning; an existing bag is never overwritten (the
command stops with an error). ``--configurations`` is a configurations YAML file (see
:func:`lfd_sim_bridge.scene.load_configurations`) or a number N: the scene's default poses
jittered by up to +-4 cm / +-15 degrees per object (seeded by ``--seed``). The teacher's seed for
demonstration k (counting from 0) is ``seed + k``.

This is the command that regenerates the shipped bags (``bags/regenerate.sh``). With
``--attach`` it drives a graph that is already running (e.g. during replay), and with
``--correction`` it records one demonstration of the rest of the task from the robot's current
state (no reset; the teacher's ``from_current_state``; ``is_correction`` set): an interactive
correction (thesis Ch. 5.3.3).
By default the graph runs in a private ROS domain (random id, localhost only) so that it never
talks to another running robot graph; ``--domain-id`` picks one.

While it records, the command holds a publisher on the recording's owner topic
(:func:`lfd_data.checks.recording_owner_topic`): if its process dies (even by SIGKILL), the
recorder sees its node leave the graph and closes the bag itself, marked interrupted. Interrupted
(Ctrl-C, SIGTERM) during a recording, it stops the robot and its recording with its token on the way
out (:func:`_stop_on_interrupt`), so the bag is complete; one cut short during the teacher's run
is marked ``lfd.interrupted`` (``lfd bag check`` fails it; its demonstration is all there is).
"""
from __future__ import annotations

import argparse
import os
import pathlib
import random
import sys
import time

from lfd_data.dds import use_lfd_profiles

OBJECT_WAIT_S = 120.0   # how long a recording waits for the robot's joint states and every task object to be seen
TASKS = ("pick_and_place", "whiteboard", "table_assembly")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--task", required=True, choices=TASKS)
    parser.add_argument("--configurations", default="",
                        help="a configurations YAML file, or a number N of jittered default configurations")
    parser.add_argument("--out", required=True, type=pathlib.Path, help="folder for the bags")
    parser.add_argument("--variant", default="", help="teacher variant (pick_and_place: fast; whiteboard: over_head)")
    parser.add_argument("--speed", type=float, default=1.0, help="teacher speed factor")
    parser.add_argument("--seed", type=int, default=0, help="seed of the sim, the jitter and the teacher (seed + k)")
    parser.add_argument("--repeat", type=int, default=1, help="demonstrations per configuration")
    parser.add_argument("--select", default="", help="comma-separated 1-based configuration numbers to record (default all)")
    parser.add_argument("--prefix", default="", help="bag/demo id prefix (default: pp for pick_and_place, wb for whiteboard)")
    parser.add_argument("--index-start", type=int, default=1, help="number of the first bag (<prefix>_<NN>)")
    parser.add_argument("--scene", default="", help="scene name or YAML (default: the task's built-in scene)")
    parser.add_argument("--real-time-factor", type=float, default=None,
                        help="sim pacing (0 = as fast as possible; default 0 with ArUco fiducials, whose rendering "
                             "paces the sim, and 1 with --ground-truth-fiducials, so the recorder keeps up)")
    parser.add_argument("--ground-truth-fiducials", action="store_true",
                        help="object poses from the simulator's ground truth instead of ArUco detection")
    parser.add_argument("--raw-joint-state-hz", type=float, default=25.0,
                        help="rate of the raw /joint_states kept in the bag (the demonstration uses all)")
    parser.add_argument("--domain-id", type=int, default=None, help="ROS_DOMAIN_ID of the graph (default: a private one)")
    parser.add_argument("--timeout", type=float, default=600.0, help="seconds allowed per teacher run")
    parser.add_argument("--attach", action="store_true",
                        help="use the sim_bridge_node and demo_recorder_node already running in this ROS domain")
    parser.add_argument("--correction-after", default="", metavar="VARIANT",
                        help="per configuration: reset, start recording, run the teacher's VARIANT (the failed attempt, e.g. "
                             "table_assembly's nominal_grasp, the stand-in for a replay that met the contingency), then the "
                             "correction from the state it left, all in one recording (is_correction; thesis Ch. 5.3.4: "
                             "recorded from the beginning of execution)")
    parser.add_argument("--correction", action="store_true",
                        help="one demonstration of the rest of the task from where the robot is now (thesis Ch. 5.3.3): "
                             "no scene reset, teacher from_current_state, recorded as a correction (usually with --attach)")


def check_arguments(args: argparse.Namespace) -> None:
    """Everything given on the command line, before any process starts (DataError, one line):
    numbers in range, a safe bag-name prefix, an output folder that can be written."""
    from lfd_data import DataError
    from lfd_data.atomic import check_output_dir
    from lfd_data.checks import check_count, check_name, check_number, check_seed

    check_number(args.speed, "--speed", minimum=0.0, maximum=10.0, strict_minimum=True)
    check_seed(args.seed, "--seed", default_marker=None)
    check_count(args.repeat, "--repeat", 1, 1000)
    check_count(args.index_start, "--index-start", 0, 10**6)
    check_number(args.timeout, "--timeout (s)", minimum=0.0, strict_minimum=True)
    check_number(args.raw_joint_state_hz, "--raw-joint-state-hz", minimum=0.0, maximum=1000.0, strict_minimum=True)
    if args.real_time_factor is not None:
        check_number(args.real_time_factor, "--real-time-factor", minimum=0.0, maximum=100.0)
    if args.domain_id is not None:
        check_count(args.domain_id, "--domain-id", 0, 232)
    if args.prefix:
        check_name(args.prefix, "--prefix")
    if args.configurations.isdigit():
        check_count(int(args.configurations), "--configurations (a number of jittered configurations)", 1, 1000)
    if any(not x.strip().isdigit() for x in args.select.split(",") if x.strip()):
        raise DataError(f"--select {args.select!r}: give comma-separated configuration numbers, e.g. 1,3")
    check_output_dir(args.out, overwrite=True, what="bag folder")   # bags are added; an existing one is never replaced


def jittered_configurations(scene, n: int, seed: int) -> list[dict]:
    """N configurations: each free object's default pose moved by up to +-4 cm and turned by up
    to +-15 degrees (objects attached to another move with it)."""
    import numpy as np

    from lfd_sim_bridge.scene import quat_yaw

    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        c = {}
        for o in scene.objects:
            if o.attached_to:
                continue
            oid = o.id
            dx, dy = rng.uniform(-0.04, 0.04, 2)
            c[oid] = {"position": [float(o.pose[0] + dx), float(o.pose[1] + dy)],
                      "yaw_deg": float(np.degrees(quat_yaw(o.pose[3:])) + rng.uniform(-15, 15))}
        out.append(c)
    return out


def _executable(name: str) -> str:
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        p = pathlib.Path(prefix) / "lib" / "lfd_sim_bridge" / name
        if p.is_file():
            return str(p)
    raise FileNotFoundError(f"{name} not found under AMENT_PREFIX_PATH (is the workspace built and sourced?)")


_READY: set = set()


class RecordingFault(RuntimeError):
    """A node of the graph died, or the recorder interrupted the recording (``watch`` said why)."""


def _call(node, client, request, timeout: float, watch=None, pending: dict | None = None, key: str = ""):
    """Call a service; ``watch()`` (a reason or None), checked while waiting, ends the wait at once
    with :class:`RecordingFault` (a dead node is not waited for until a service time-out).
    ``pending[key]``: the request's future while it is waiting (for a clean-up that is interrupted
    meanwhile: the answer may still come)."""
    import rclpy

    def check() -> None:
        why = watch() if watch is not None else None
        if why:
            raise RecordingFault(why)

    end = time.monotonic() + 30.0
    while not client.wait_for_service(timeout_sec=0.5):
        check()
        if time.monotonic() > end:
            raise RuntimeError(f"service {client.srv_name} is not available")
    if id(client) not in _READY:
        # A request sent the moment a service appears can lose its reply (the server has not yet
        # matched this client's reply reader): let discovery finish both ways first.
        end = time.monotonic() + 0.7
        while time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.05)
        _READY.add(id(client))
    fut = client.call_async(request)
    if pending is not None:
        pending[key] = fut
    end = time.monotonic() + timeout
    while not fut.done():
        rclpy.spin_once(node, timeout_sec=0.1)
        check()
        if time.monotonic() > end:
            raise RuntimeError(f"service {client.srv_name} did not answer within {timeout:.0f} s")
    if pending is not None:
        pending.pop(key, None)
    return fut.result()


def _wait_future(node, fut, timeout: float):
    """The result of a request already sent, waited for at most ``timeout`` s (None: no answer)."""
    import rclpy

    end = time.monotonic() + timeout
    while not fut.done() and time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.1)
    return fut.result() if fut.done() else None


def _stop_on_interrupt(node, held: dict, halt, stop_rec, how: str, watch=None, start_wait: float = 10.0) -> str:
    """Ctrl-C / SIGTERM (``how``: 'interrupted' / 'terminated') while this command records: stop
    the robot and the recording with its token, so the bag is complete (no `lfd bag repair`);
    one cut short during the teacher's run is marked ``lfd.interrupted``. ``held``: the token and
    bag path of the recording it holds, the start or stop request still in flight, whether the
    teacher runs; ``start_wait``: how long a start's answer is waited for. Returns what became of
    the bag (one line; empty when nothing was recording)."""
    from lfd_data import DataError, bags
    from lfd_msgs.srv import StopRecording
    from std_srvs.srv import Trigger

    start = held.get("start")
    if start is not None and not held.get("token"):   # the start was asked: its answer may still come
        r = _wait_future(node, start, start_wait)
        if r is None:
            return ("the start of a recording was not answered; a recording it started has no owner: close it with "
                    "`ros2 service call /lfd/recorder/close_orphaned std_srvs/srv/Trigger`")
        if r.success:
            held.update(token=r.recording_token, bag=r.bag_path, demo_id=held.get("demo_id"))
    token = held.get("token")
    if not token:
        return ""
    demo_id, during = held.get("demo_id", "?"), held.get("teacher", False)
    try:
        if during:
            _call(node, halt, Trigger.Request(), 10, watch)   # the teacher stops where it is
        stop = held.get("stop")
        s = _wait_future(node, stop, 60.0) if stop is not None else \
            _call(node, stop_rec, StopRecording.Request(recording_token=token), 60, watch)
    except (RuntimeError, DataError) as exc:
        s, why = None, f"could not stop its recording ({exc})"
    else:
        why = "the recorder did not answer the stop"
    if s is None:   # (the recorder closes it when this command's node has left the graph)
        return (f"{demo_id}: {why}; the recorder closes the recording once this command has left the graph "
                f"(else: /lfd/recorder/close_orphaned)")
    if not s.success:
        return f"{demo_id}: {s.message}"
    if not during:
        return f"{demo_id}: the teacher had finished; the bag is complete: {s.message}"
    reason = f"lfd record was {how} during the teacher's run; the demonstration ends there"
    try:
        bags.mark_interrupted(s.bag_path, reason)
    except DataError as exc:
        return f"{demo_id}: stopped ({s.message}), but not marked interrupted: {exc}"
    return f"{demo_id}: {s.message}; marked interrupted ({reason})"


def _stop_after_fault(node, names, procs, halt, stop_rec, token: str) -> str:
    """After a fault during a teacher run: stop the robot and the recording (``token``: its owner
    token) where the nodes are still alive; returns what the recorder answered."""
    from lfd_msgs.srv import StopRecording
    from std_srvs.srv import Trigger

    alive = {exe for (p, _), exe in zip(procs, names) if p.poll() is None} if procs else {"sim_bridge_node", "demo_recorder_node"}
    message = "the recorder is gone: its bag is as it was left on disk (`lfd bag repair` completes it)"
    try:
        if "sim_bridge_node" in alive:
            _call(node, halt, Trigger.Request(), 10)
        if "demo_recorder_node" in alive:
            message = _call(node, stop_rec, StopRecording.Request(recording_token=token), 60).message
    except RuntimeError as exc:
        message = f"stopping failed: {exc}"
    return message


def _save_phases(bag_path: str, demo_id: str, args, seed: int, published: list[str]) -> None:
    """``teacher_phases.yaml`` beside the bag: the teacher's steps of this run (the bridge's last
    /lfd/teacher_phases message with this seed), in the demonstration's time (from its first step)."""
    import json

    from lfd_data import bags
    from lfd_data.phases import phases_from_steps, save_phases

    runs = [json.loads(x) for x in published]
    runs = [r for r in runs if int(r.get("seed", -1)) == seed and r.get("task_name") == args.task and r.get("motions")]
    if not runs:
        print(f"  {demo_id}: the bridge published no teacher phases; the bag has no teacher_phases.yaml", flush=True)
        return
    motions = runs[-1]["motions"]
    if len(motions) != 1:
        print(f"  {demo_id}: the teacher made {len(motions)} motions; teacher_phases.yaml holds the first", flush=True)
    m = motions[0]
    start_ns = int(bags.bag_custom_data(bag_path)["lfd.start_ns"])
    save_phases(bag_path, phases_from_steps(
        demo_id, args.task, int(m["arm"]), [tuple(x) for x in m["steps"]], (int(m["start_ns"]) - start_ns) * 1e-9,
        variant=args.variant, teacher_seed=seed,
        source=f"recorded by lfd record from the sim bridge's /lfd/teacher_phases (speed {runs[-1].get('speed', 1.0):g})"))


def run(args: argparse.Namespace) -> int:
    import subprocess

    from lfd_data import DataError
    from lfd_sim_bridge.scene import load_configurations, load_scene

    scene_name = args.scene or args.task
    if args.real_time_factor is None:
        args.real_time_factor = 1.0 if args.ground_truth_fiducials else 0.0
    if not args.configurations and not args.correction:
        print("lfd record: --configurations is required (unless --correction)", file=sys.stderr)
        return 2
    try:
        check_arguments(args)
        scene = load_scene(scene_name)
        if args.correction:
            configs = [None]
        elif pathlib.Path(args.configurations).suffix in (".yaml", ".yml") or not args.configurations.isdigit():
            cfg_scene, configs = load_configurations(args.configurations)
            if not args.scene:
                scene_name, scene = cfg_scene, load_scene(cfg_scene)
        else:
            configs = jittered_configurations(scene, int(args.configurations), args.seed)
        numbers = [int(x) for x in args.select.split(",") if x.strip()] or list(range(1, len(configs) + 1))
        if any(not 1 <= k <= len(configs) for k in numbers):
            raise DataError(f"--select {args.select}: there are {len(configs)} configurations")
        # the task objects: those with a fiducial marker (what the recorder must have seen)
        required = [scene.marker_objects[m].id for m in sorted(scene.marker_objects)]
    except (DataError, ValueError) as exc:
        print(f"lfd record: {exc}", file=sys.stderr)
        return 2
    prefix = args.prefix or {"pick_and_place": "pp", "whiteboard": "wb", "table_assembly": "ta"}[args.task]
    plan = []
    index = args.index_start
    for k in numbers:
        for _ in range(max(1, args.repeat)):
            plan.append((f"{prefix}_{index:02d}", k, configs[k - 1]))
            index += 1
    if args.correction:
        plan = plan[:1]
    args.out.mkdir(parents=True, exist_ok=True)
    clash = [d for d, _, _ in plan if (args.out / d).exists()]
    if clash:
        print(f"lfd record: bags {clash} exist already in {args.out}; lfd never overwrites recorded data", file=sys.stderr)
        return 2

    if args.domain_id is not None:
        domain = args.domain_id
    elif args.attach:
        domain = int(os.environ.get("ROS_DOMAIN_ID", "0") or 0)
    else:
        domain = random.SystemRandom().randrange(1, 102)
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    if args.domain_id is None and not args.attach:
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ.update({k: env[k] for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE") if k in env})
    import tempfile

    logs = pathlib.Path(tempfile.mkdtemp(prefix="lfd-record-"))
    procs = []

    def start(exe, params):
        cmd = [_executable(exe), "--ros-args"]
        for key, v in params.items():
            v = ("true" if v else "false") if isinstance(v, bool) else ("[" + ",".join(v) + "]" if isinstance(v, list) else v)
            cmd += ["-p", f"{key}:={v}"]
        log = open(logs / f"{exe}.log", "w")
        procs.append((subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=env, start_new_session=True), log))
        names.append(exe)

    names: list[str] = []

    import signal

    import rclpy

    from std_msgs.msg import String

    from lfd_msgs.msg import SceneObject
    from lfd_msgs.srv import ResetScene, RunTeacher, StartRecording, StopRecording
    from lfd_data.conversions import pose_to_msg

    print(f"lfd record: {len(plan)} demonstrations of {args.task!r} into {args.out} (ROS_DOMAIN_ID {domain}, seed {args.seed})")
    if not args.attach:
        start("sim_bridge_node", {"scene": scene_name, "seed": str(args.seed), "real_time_factor": repr(float(args.real_time_factor)),
                                  "fiducial_noise": not args.ground_truth_fiducials})
        start("demo_recorder_node", {"bag_dir": str(args.out.resolve()), "required_objects": required,
                                     "raw_joint_state_hz": repr(float(args.raw_joint_state_hz)),
                                     "max_sighting_age": "0.5"})   # sightings from before the reset do not count
    from rclpy.signals import SignalHandlerOptions

    # lfd's own handlers turn Ctrl-C / SIGTERM into KeyboardInterrupt; rclpy's would also shut the
    # context down, and this command still needs it then to stop its recording (_stop_on_interrupt)
    use_lfd_profiles()   # (lfd_data.dds; the node processes were started with it too)
    rclpy.init(domain_id=domain, signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("lfd_record")
    from rclpy.qos import DurabilityPolicy, QoSProfile

    teacher_phases: list = []
    node.create_subscription(String, "/lfd/teacher_phases", lambda m: teacher_phases.append(m.data),
                             QoSProfile(depth=10, durability=DurabilityPolicy.TRANSIENT_LOCAL))
    import json

    recorder: dict = {}   # the recorder's latched status (lfd_sim_bridge.recorder_node.STATUS_TOPIC)

    def on_status(m) -> None:
        recorder.clear()
        recorder.update(json.loads(m.data))

    node.create_subscription(String, "/lfd/recorder/status", on_status,
                             QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
    recording: list[str] = []   # the demo id this command is recording now

    def watch() -> str | None:
        for (p, _), exe in zip(procs, names):
            if p.poll() is not None:
                return f"{exe} died (exit status {p.returncode}; its log: {logs / (exe + '.log')})"
        if recording and recorder.get("demo_id") == recording[0] and recorder.get("fault"):
            return f"the recorder interrupted the recording: {recorder['fault']}"
        return None

    code = 0
    held: dict = {}   # the recording this command holds (see _stop_on_interrupt)
    owner_pub: list = []   # its publisher on the recording's owner topic, while it records

    def release() -> None:
        while owner_pub:
            node.destroy_publisher(owner_pub.pop())
        held.clear()

    try:
        reset = node.create_client(ResetScene, "/lfd/reset_scene")
        teach = node.create_client(RunTeacher, "/lfd/run_teacher")
        start_rec = node.create_client(StartRecording, "/lfd/start_recording")
        stop_rec = node.create_client(StopRecording, "/lfd/stop_recording")
        from std_srvs.srv import Trigger

        halt = node.create_client(Trigger, "/lfd/stop")
        for i, (demo_id, k, config) in enumerate(plan):
            t_wall = time.monotonic()
            if recorder.get("state") == "recording":   # someone else's recording: touch nothing
                raise RuntimeError(f"{demo_id}: the recorder is recording {recorder.get('demo_id')!r} into "
                                   f"{recorder.get('bag_path')} for another caller; not resetting the scene under it")
            if config is not None:
                configured = scene.with_object_poses(config)
                objs = [SceneObject(object_id=oid, pose=pose_to_msg(configured.object(oid).pose)) for oid in config]
                r = _call(node, reset, ResetScene.Request(scene="", objects=objs), 60, watch)
                if not r.success:
                    raise RuntimeError(f"{demo_id}: reset failed: {r.message}")
                time.sleep(1.0)  # objects settle; fiducials of the new configuration arrive
            req = StartRecording.Request(task_name=args.task, demo_id=demo_id, bag_path=str((args.out / demo_id).resolve()),
                                         required_objects=required, active_arm=0,
                                         is_correction=bool(args.correction or args.correction_after))
            deadline = time.monotonic() + OBJECT_WAIT_S
            waited = False
            while True:
                held["demo_id"] = demo_id
                r = _call(node, start_rec, req, 30, watch, pending=held, key="start")
                if r.success or "have not been seen" not in r.message and "no /joint_states" not in r.message:
                    break
                if time.monotonic() > deadline:
                    waited = True
                    break
                time.sleep(0.5)
            if not r.success:
                raise RuntimeError(f"{demo_id}: {r.message}" + (f" (waited {OBJECT_WAIT_S:.0f} s)" if waited else ""))
            held.update(token=r.recording_token, bag=r.bag_path)
            from lfd_data.node_runner import hold_recording

            # this command's node holds the recording while it lives (the recorder watches it)
            owner_pub.append(hold_recording(node, r.recording_token, "lfd record", demo_id))
            seed = args.seed + args.index_start - 1 + i
            teacher_phases.clear()
            recording[:] = [demo_id]
            held["teacher"] = True
            try:
                if args.correction_after and config is not None:
                    # the failed attempt, recorded: the thesis' robot records "from the beginning of
                    # execution" and the correction trajectory is that recording plus the teacher's
                    # demonstration of the rest (Ch. 5.3.4), so the correction's segments follow the
                    # attempt's in its sequence (the FSA's edge from the failed grasp to the re-grasp)
                    # instead of starting at START in the middle of the task
                    t = _call(node, teach, RunTeacher.Request(task_name=args.task, variant=args.correction_after,
                                                              speed=args.speed, seed=args.seed + 1000 + i,
                                                              recording_token=r.recording_token), args.timeout, watch)
                    if not t.success:
                        raise RuntimeError(f"{demo_id}: the attempt before the correction failed: {t.message}")
                    time.sleep(1.0)
                t = _call(node, teach, RunTeacher.Request(task_name=args.task, variant=args.variant, speed=args.speed,
                                                          seed=seed, from_current_state=bool(args.correction or args.correction_after),
                                                          recording_token=r.recording_token),   # this recording's owner
                          args.timeout, watch)
            except RecordingFault as fault:   # stop the robot, keep what was recorded, say what happened
                raise RuntimeError(f"{demo_id}: {fault}; {_stop_after_fault(node, names, procs, halt, stop_rec, r.recording_token)}") from None
            held["teacher"] = False
            recording.clear()
            s = _call(node, stop_rec, StopRecording.Request(recording_token=r.recording_token), 120, watch,
                      pending=held, key="stop")
            release()
            if not t.success:
                raise RuntimeError(f"{demo_id}: teacher failed: {t.message} (the partial bag is kept: {s.bag_path})")
            if not s.success:
                raise RuntimeError(f"{demo_id}: {s.message}")
            _save_phases(s.bag_path, demo_id, args, seed, teacher_phases)
            size = sum(f.stat().st_size for f in pathlib.Path(s.bag_path).iterdir()) / 1024
            print(f"  {demo_id}: configuration {k if config is not None else '(current state)'}, variant {args.variant or '-'}, seed {seed}: {s.num_steps} steps, "
                  f"{size:.0f} KiB, {time.monotonic() - t_wall:.0f} s  ({t.message})", flush=True)
            if "warning" in s.message:
                print(f"  {demo_id}: {s.message}", flush=True)
    except (RuntimeError, DataError) as exc:
        print(f"lfd record: {exc}  (node logs in {logs})", file=sys.stderr)
        code = 1
    except KeyboardInterrupt as exc:   # Ctrl-C or SIGTERM (lfd_executive.cli.Terminated): the recording is
        # stopped first (its bag complete), the nodes below, then lfd's run_command says 'interrupted' /
        # 'terminated' (status 130 / 143)
        how = "terminated" if type(exc).__name__ == "Terminated" else "interrupted"
        said = _stop_on_interrupt(node, held, halt, stop_rec, how, watch) if held else ""
        if said:
            print(f"lfd record: {said}", file=sys.stderr, flush=True)
        raise
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        for p, log in procs:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGINT)
        for p, log in procs:
            try:
                p.wait(15)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()
            log.close()
    return code
