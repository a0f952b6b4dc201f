"""Bad inputs and faults, tried as a user would (issue 14: nothing lost, nothing silently wrong).

Every case asserts what the user gets: one line naming the problem and a non-zero exit status
(commands, called in-process through ``lfd``'s own ``main``), or ``success=False`` with a message
(services and actions, over DDS, the node still alive afterwards); and that no file that existed
before was changed. The node cases reuse one process per node for all their requests.
"""
from __future__ import annotations

import hashlib
import math
import os
import pathlib
import signal
import subprocess
import sys
import time

import pytest

from lfd_data import DataError

ROOT = pathlib.Path(__file__).resolve().parents[1]
PP = ROOT / "bags" / "pick_and_place"


def lfd(capsys, *argv) -> tuple[int, str, str]:
    """Run ``lfd ARGV...`` in-process; (exit status, stdout, stderr)."""
    from lfd_executive.cli import main

    capsys.readouterr()
    try:
        rc = main([str(a) for a in argv])
    except SystemExit as exc:   # argparse's own refusals
        rc = exc.code
    out, err = capsys.readouterr()
    return rc, out, err


def snapshot(folder: pathlib.Path) -> dict[str, str]:
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def one_line(err: str, *expected: str) -> str:
    lines = [x for x in err.strip().splitlines() if x.strip()]
    assert len(lines) == 1, err
    for e in expected:
        assert e in lines[0], (e, lines[0])
    return lines[0]


@pytest.fixture
def work(tmp_path):
    """A folder with an existing result, model, FSA output and a text file named .npz."""
    (tmp_path / "seg.json").write_text('{"old": "result"}')
    (tmp_path / "model").mkdir()
    (tmp_path / "model" / "model.json").write_text('{"old": "model"}')
    (tmp_path / "fsa").mkdir()
    (tmp_path / "fsa" / "fsa.json").write_text("old fsa")
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "notes.txt").write_text("not lfd's")
    (tmp_path / "text.npz").write_text("these are not arrays\n")
    (tmp_path / "broken_seg.json").write_text('{"format": "lfd.segmentation", "demos": [{"name": 3}]')
    (tmp_path / "a_file").write_text("x")
    return tmp_path


CLI_CASES = [
    # (arguments, what the one line must say, exit status)
    (["segment", PP, "--out", "{w}/missing/seg.json"], "folder {w}/missing does not exist", 2),
    (["segment", PP, "--out", "{w}/seg.json"], "exists already (use --overwrite", 2),
    (["segment", PP, "--out", "{w}/other"], "it is a folder", 2),
    (["segment", PP, "--out", "{w}/new.json", "--plot", "{w}/seg.json"], "plot {w}/seg.json exists already", 2),
    (["segment", PP, "--out", "{w}/a_file/seg.json"], "is not a folder", 2),
    (["segment", PP, "--out", "{w}/new.json", "--jobs", "-2"], "jobs must be >= 0", 2),
    (["segment", PP, "--out", "{w}/new.json", "--smoothing-radius", "-1"], "smoothing_radius must be >= 0", 2),
    (["segment", PP, "--out", "{w}/new.json", "--chains", "0"], "chains and iterations must be >= 1", 2),
    (["segment", PP, "--out", "{w}/new.json", "--seed", "-5"], "seed must lie in 0 ..", 2),
    (["segment", "{w}/text.npz", "--out", "{w}/new.json"], "is not a NumPy .npz archive", 2),
    (["segment", "{w}/nothing.npz", "--out", "{w}/new.json"], "no such file", 2),
    (["learn", PP, "--out", "{w}/model"], "already holds a model", 1),
    (["learn", PP, "--out", "{w}/other"], "is not empty and holds no model", 1),
    (["learn", PP, "--out", "{w}/a_file"], "it is a file, not a folder", 1),
    (["learn", PP, "--out", "{w}/m2", "--jobs", "-2"], "jobs must be >= 0", 1),
    (["learn", PP, "--out", "{w}/m2", "--chains", "0"], "chains and iterations must be >= 1", 1),
    (["learn", PP, "--out", "{w}/m2", "--frame-threshold", "-0.1"], "--frame-threshold (m) must be >= 0", 1),
    (["frames", PP, "-s", "{w}/broken_seg.json", "-o", "{w}/f.json"], "segmentation file is not valid JSON", 1),
    (["frames", PP, "-s", "{w}/broken_seg.json", "-o", "{w}/seg.json"], "output {w}/seg.json exists already", 1),
    (["frames", PP, "-s", "{w}/seg.json", "-o", "{w}/seg.json", "--overwrite"], "is the input segmentation", 1),
    (["frames", PP, "-s", "{w}/broken_seg.json", "-o", "{w}/f.json", "--distance-threshold", "nan"],
     "--distance-threshold (m) must be a finite number", 1),
    (["fsa", PP, "-s", "{w}/broken_seg.json", "-o", "{w}/fsa"], "FSA file {w}/fsa/fsa.json exists already", 1),
    (["fsa", PP, "-s", "{w}/broken_seg.json", "-o", "{w}/fsa2"], "segmentation file is not valid JSON", 1),
    (["fsa", PP, "-s", "{w}/broken_seg.json", "-o", "{w}/a_file"], "it is a file, not a folder", 1),
    (["demo", "--out", "{w}/d", "--chains", "0"], "--chains must lie in 1 .. 1000", 1),
    (["demo", "--out", "{w}/d", "--timeout", "0"], "--timeout (s) must be > 0", 1),
    (["demo", "--out", "{w}/a_file"], "it is a file, not a folder", 1),
    (["demo", "--out", "{w}/d", "--model", "{w}/other"], "holds no model", 1),
    (["record", "--task", "pick_and_place", "--configurations", "2", "--out", "{w}/r", "--repeat", "0"],
     "--repeat must lie in 1 .. 1000", 2),
    (["record", "--task", "pick_and_place", "--configurations", "2", "--out", "{w}/r", "--prefix", "../x"],
     "--prefix '../x' is not a safe name", 2),
    (["record", "--task", "pick_and_place", "--configurations", "2", "--out", "{w}/r", "--speed", "inf"],
     "--speed must be a finite number", 2),
    (["record", "--task", "pick_and_place", "--configurations", "0", "--out", "{w}/r"],
     "--configurations (a number of jittered configurations) must lie in 1 ..", 2),
    (["bag", "info", "{w}/nothing"], "does not exist", 1),
    (["bag", "repair", "{w}/other"], "holds no .mcap file", 1),
]


@pytest.mark.parametrize("argv, message, status", CLI_CASES, ids=[" ".join(map(str, c[0][:1] + c[0][-2:])) for c in CLI_CASES])
def test_commands_refuse_bad_input_with_one_line_before_any_work(work, capsys, argv, message, status):
    before = snapshot(work)
    rc, out, err = lfd(capsys, *[str(a).format(w=work) for a in argv])
    one_line(err, message.format(w=work))
    assert rc == status
    assert snapshot(work) == before                # nothing that existed was changed, nothing written
    assert not [p for p in work.rglob(".*") if p.name.startswith(".")]   # no temporary files left


CONFIGURATIONS = {
    "off_table": ("configurations:\n  - {red_block: {position: [0.2, 0.1]}}\n", "is off the table"),
    "overlapping": ("configurations:\n  - {red_block: {position: [0.6, 0.1]}, green_block: {position: [0.61, 0.1]}}\n",
                    "overlap"),
    "below_table": ("configurations:\n  - {red_block: {position: [0.6, 0.2, 0.70], yaw_deg: 0}}\n",
                    "below the table top"),
    "empty": ("configurations: []\n", "the list 'configurations' is empty"),
    "unknown_object": ("configurations:\n  - {unicorn: {position: [0.6, 0.1]}}\n", "has no object 'unicorn'"),
}


@pytest.mark.parametrize("case", sorted(CONFIGURATIONS))
def test_demo_and_record_refuse_configurations_a_table_cannot_hold(work, capsys, case):
    text, message = CONFIGURATIONS[case]
    cfg = work / f"{case}.yaml"
    cfg.write_text("scene: pick_and_place\n" + text)
    before = snapshot(work)
    rc, _, err = lfd(capsys, "demo", "--out", work / "d", "--configurations", cfg)
    one_line(err, message)
    assert rc == 1 and snapshot(work) == before
    rc, _, err = lfd(capsys, "record", "--task", "pick_and_place", "--configurations", cfg, "--out", work / "r")
    one_line(err, message)
    assert rc == 2 and not (work / "r").exists()


def test_an_existing_output_is_replaced_only_with_overwrite_and_atomically(work, capsys, monkeypatch):
    """--overwrite replaces; a write that fails half-way (full disk, injected) leaves the old
    file as it was, says so in one line, and leaves no temporary file behind."""
    from lfd_data import Segmentation, atomic

    seg = Segmentation([], 0, 0.0, 0, 0, [], {})
    target = work / "seg.json"

    def full_disk(fd):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(atomic.os, "fsync", full_disk)
    with pytest.raises(DataError, match=r"cannot write .*seg.json: No space left on device \(the old file is unchanged\)"):
        seg.save(str(target))
    assert target.read_text() == '{"old": "result"}'
    assert sorted(p.name for p in work.iterdir() if p.name.startswith(".")) == []
    monkeypatch.undo()
    seg.save(str(target))
    assert Segmentation.load(str(target)).num_motion_categories == 0


def test_a_model_folder_is_swapped_in_only_when_complete(work, monkeypatch):
    """A failure while writing a model (here: its FSA picture) leaves the old model folder as it
    was and no half-written folder beside it; a complete write replaces it."""
    from lfd_data import atomic

    old = snapshot(work / "model")
    with pytest.raises(DataError, match=r"disk full \(the old one is unchanged\)"):
        with atomic.directory_aside(work / "model") as staged:
            (staged / "model.json").write_text("new")
            raise DataError("disk full")
    with pytest.raises(DataError, match=r"cannot write .*model: No space left on device \(the old one is unchanged\)"):
        with atomic.directory_aside(work / "model") as staged:
            raise OSError(28, "No space left on device")
    assert snapshot(work / "model") == old
    assert [p.name for p in work.iterdir() if p.name.startswith(".")] == []
    with atomic.directory_aside(work / "model") as staged:
        (staged / "model.json").write_text("new")
    assert (work / "model" / "model.json").read_text() == "new"
    assert [p.name for p in work.iterdir() if p.name.startswith(".")] == []


def test_names_that_become_paths_are_checked():
    from lfd_data.checks import check_name, check_path

    for bad in ("../../../elsewhere/x", "a/b", "..", ".hidden", "", "x" * 200, "a\x00b", "é"):
        with pytest.raises(DataError, match="is not a safe name"):
            check_name(bad, "demo_id")
    assert check_name("pp_01.v2-a") == "pp_01.v2-a"
    with pytest.raises(DataError, match="must not contain '..'"):
        check_path("/tmp/../etc/x", "bag_path")
    with pytest.raises(DataError, match="the last part of bag_path"):
        check_path("/tmp/bags/x y", "bag_path", name_last=True)


def test_ctrl_c_and_a_closed_pipe_end_commands_quietly():
    from lfd_executive.cli import run_command

    def interrupted(args):
        raise KeyboardInterrupt

    def disk_full(args):
        raise OSError(28, "No space left on device", "/x/seg.json")

    import contextlib
    import io

    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        assert run_command("lfd learn", interrupted, None) == 130
        assert run_command("lfd segment", disk_full, None) == 1
    assert err.getvalue().split("\n")[1:] == ["lfd learn: interrupted", "lfd segment: No space left on device: /x/seg.json", ""]
    # `lfd bag info | head -1`: the rest of the output goes nowhere, no traceback, status of a pipe
    proc = subprocess.run(f"{ROOT / '.venv' / 'bin' / 'lfd'} bag info {PP / 'pp_01'} | head -1", shell=True,
                          capture_output=True, text=True, timeout=60)
    assert proc.stdout.startswith("bag:") and proc.stderr == "", proc.stderr


def short_and_malformed_messages():
    """(a 2-step demonstration message, {what is wrong: (message with wrong dimensions, expected error)})
    from the shipped pp_01."""
    from lfd_data import bags, conversions

    def msg():
        return conversions.demonstration_to_msg(bags.read_demonstration(PP / "pp_01"))

    short = msg()
    short.demo_id, short.steps, short.arm_switches = "short", short.steps[:2], []
    wrong = {}
    m = msg()
    m.steps[3].joint_state.position = list(m.steps[3].joint_state.position)[:-1]
    wrong["joint positions"] = (m, r"demonstration 'pp_01' step 3: \d+ joint positions for \d+ joint names")
    m = msg()
    m.steps[4].joint_state.name, m.steps[4].joint_state.position = ["x"], [0.0]
    wrong["joint names"] = (m, r"demonstration 'pp_01' step 4: joint names \['x'\] differ from step 0's")
    m = msg()
    m.steps[5].object_poses = m.steps[5].object_poses[:1]
    wrong["object poses"] = (m, r"demonstration 'pp_01' step 5: 1 object poses for 2 objects")
    m = msg()
    m.marker_ids = [1]
    wrong["marker ids"] = (m, r"demonstration 'pp_01': 1 marker ids for 2 objects")
    return short, wrong


def test_demonstrations_with_wrong_dimensions_are_refused_naming_the_step():
    from lfd_data import conversions

    _, wrong = short_and_malformed_messages()
    for what, (m, match) in wrong.items():
        with pytest.raises(DataError, match=match):
            conversions.demonstration_from_msg(m).validate()


def test_arm_trajectories_with_nan_wrong_dimensions_or_bad_times_are_refused():
    """What the bridge checks before an arm moves (topic commands and /lfd/execute_trajectory goals)."""
    from builtin_interfaces.msg import Duration
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    from lfd_sim_bridge.bridge_node import trajectory_arrays

    joints = [f"j{i}" for i in range(7)]

    def traj(points, names=joints):
        return JointTrajectory(joint_names=names, points=[JointTrajectoryPoint(
            positions=q, time_from_start=Duration(sec=int(t), nanosec=int(round(t % 1 * 1e9)))) for t, q in points])

    good = [(0.0, [0.0] * 7), (0.5, [0.1] * 7)]
    times, q = trajectory_arrays(traj(good), joints)
    assert times.tolist() == [0.0, 0.5] and q.shape == (2, 7)
    cases = [
        (traj([(0.0, [0.0] * 7), (0.5, [math.nan] + [0.1] * 6)]), "trajectory has NaN or infinite values"),
        (traj([(0.0, [0.0] * 7), (0.5, [0.1] * 6)]), "trajectory point 1 has 6 positions for 7 joints"),
        (traj(good, joints[:6]), r"trajectory lacks joints \['j6'\]"),
        (traj([]), "trajectory has no points"),
        (traj([(0.5, [0.0] * 7), (0.5, [0.1] * 7)]), "times_from_start must be >= 0 and strictly increasing"),
    ]
    for msg, match in cases:
        with pytest.raises(DataError, match=match):
            trajectory_arrays(msg, joints)


@pytest.fixture(scope="module")
def bad_bags(tmp_path_factory):
    """Bag folders as a crash, a copy or a user can leave them: an empty (0-byte) and a garbage
    .mcap beside a valid metadata.yaml, a folder that holds no bag, a 2-step demonstration."""
    import shutil

    from lfd_data import bags, conversions

    w = tmp_path_factory.mktemp("bad_bags")
    for kind, data in (("empty", b""), ("garbage", bytes(range(256)) * 20)):
        (w / kind / "pp_01").mkdir(parents=True)
        shutil.copy(PP / "pp_01" / "metadata.yaml", w / kind / "pp_01")
        (w / kind / "pp_01" / "pp_01.mcap").write_bytes(data)
    (w / "no_bags" / "notes").mkdir(parents=True)
    short, _ = short_and_malformed_messages()
    bags.write_demonstration_bag(w / "short" / "short", conversions.demonstration_from_msg(short))
    return w


BAD_BAGS = {"empty": "cannot read bag", "garbage": "cannot read bag", "no_bags": "holds no bag folders",
            "short": "demonstration 'short' has 2 steps; at least 5 are needed"}


@pytest.mark.parametrize("command, status", [("segment", 2), ("learn", 1)])
@pytest.mark.parametrize("kind", sorted(BAD_BAGS))
def test_empty_malformed_and_too_short_bags_are_refused_in_one_line(bad_bags, tmp_path, capsys, kind, command, status):
    before = snapshot(bad_bags)
    out = tmp_path / ("seg.json" if command == "segment" else "model")
    rc, _, err = lfd(capsys, command, bad_bags / kind, "--out", out, "--chains", "1", "--iterations", "5")
    # one line naming the problem (lfd learn's progress lines before it aside), the last one
    problems = [x for x in err.strip().splitlines() if x.startswith(f"lfd {command}")]
    assert len(problems) == 1 and BAD_BAGS[kind] in problems[0] and err.strip().endswith(problems[0]), err
    assert "Traceback" not in err and rc == status and not out.exists() and snapshot(bad_bags) == before



def test_bag_check_reports_a_demonstration_too_short_for_segmentation(bad_bags, tmp_path, capsys):
    """`lfd bag check` fails a demonstration the segmenter would refuse (the 2-step one, and one
    step below the segmenter's minimum) and passes one of exactly that minimum."""
    from lfd_data import SEGMENTATION_MIN_STEPS, bags, conversions

    from lfd_segmentation.config import SegmentationConfig
    from lfd_segmentation.core import segment_demonstrations

    def bag_of(steps: int) -> pathlib.Path:
        m = conversions.demonstration_to_msg(bags.read_demonstration(PP / "pp_01"))
        m.demo_id, m.steps, m.arm_switches = f"pp_{steps}_steps", m.steps[:steps], []
        path = tmp_path / f"s{steps}" / m.demo_id
        bags.write_demonstration_bag(path, conversions.demonstration_from_msg(m))
        return path

    rc, out, _ = lfd(capsys, "bag", "check", bad_bags / "short")
    assert rc == 1 and out.startswith("FAIL") and ("demonstration 'short' has 2 steps, too short for segmentation "
                                                   f"(at least {SEGMENTATION_MIN_STEPS} are needed)") in out, out
    below, least = bag_of(SEGMENTATION_MIN_STEPS - 1), bag_of(SEGMENTATION_MIN_STEPS)
    rc, out, _ = lfd(capsys, "bag", "check", below)
    assert rc == 1 and f"has {SEGMENTATION_MIN_STEPS - 1} steps, too short for segmentation" in out, out
    with pytest.raises(DataError, match=f"has {SEGMENTATION_MIN_STEPS - 1} steps; at least {SEGMENTATION_MIN_STEPS}"):
        segment_demonstrations(bags.read_demonstrations(below), SegmentationConfig(chains=1, iterations=1))
    rc, out, _ = lfd(capsys, "bag", "check", least)
    assert rc == 0 and out.startswith("OK") and f"({SEGMENTATION_MIN_STEPS} steps)" in out, out

# -- services and actions over DDS --------------------------------------------------------------
INT_LIMITS = {"int8": (-2**7, 2**7 - 1), "int16": (-2**15, 2**15 - 1), "int32": (-2**31, 2**31 - 1),
              "int64": (-2**63, 2**63 - 1), "uint8": (0, 255), "uint16": (0, 2**16 - 1), "uint32": (0, 2**32 - 1),
              "uint64": (0, 2**64 - 1), "octet": (0, 255), "byte": (0, 255)}


def extremes(request_type):
    """(field, value) for every numeric field of ``request_type``: negative, zero and huge."""
    out = []
    for name, ftype in request_type.get_fields_and_field_types().items():
        if ftype in INT_LIMITS:
            lo, hi = INT_LIMITS[ftype]
            out += [(name, v) for v in sorted({lo, -12345 if lo < 0 else 0, 0, hi}) if lo <= v <= hi]
        elif ftype in ("double", "float"):
            out += [(name, v) for v in (-1e300, 0.0, 1e300, -math.inf, math.nan)]
    return out


NODES = [  # package, executable, parameters, services it serves (the actions reuse their checks)
    ("lfd_segmentation", "segmentation_node", {}, ["SegmentDemonstrations:/lfd/segment"]),
    ("lfd_frames", "frame_detection_node", {}, ["DetectFrames:/lfd/detect_frames"]),
    ("lfd_fsa", "fsa_node", {}, ["BuildFsa:/lfd/build_fsa", "ClassifyNextNode:/lfd/classify_next_node"]),
    ("lfd_executive", "dmp_planner_node", {}, ["LearnDmp:/lfd/learn_dmp", "PlanDmp:/lfd/plan_dmp"]),
    ("lfd_executive", "learning_node", {"stage_wait_timeout": 0.5}, ["LearnTask:/lfd/learn_task"]),
    ("lfd_executive", "executive_node", {}, ["Replay:/lfd/replay", "LearnTask:/lfd/relearn"]),
    ("lfd_sim_bridge", "demo_recorder_node", {}, ["StartRecording:/lfd/start_recording"]),
    ("lfd_sim_bridge", "sim_bridge_node", {"fiducial_noise": False, "real_time_factor": 1.0}, ["RunTeacher:/lfd/run_teacher"]),
]


@pytest.mark.integration
def test_every_service_survives_every_numeric_field_at_its_extremes(ros_node, start_node, tmp_path, bad_bags):
    """Every numeric request field at negative / zero / huge / non-finite values: an answer
    (refused with a message, or a harmless success), never a dead node; then the seed of the
    issue (-12345, which killed segmentation_node) and a path-traversing demo id are refused."""
    import lfd_msgs.srv as srv

    from harness import call_service

    procs = []
    for pkg, exe, params, _ in NODES:
        extra = {"bag_dir": str(tmp_path / "bags")} if exe == "demo_recorder_node" else {}
        procs.append(start_node(pkg, exe, parameters={**params, **extra}))
    for p, (_, _, _, services) in zip(procs, NODES):
        p.wait_for(ros_node, services=[s.split(":")[1] for s in services], timeout=60)
    answered, recording_token = 0, ""
    for p, (_, exe, _, services) in zip(procs, NODES):
        for spec in services:
            type_name, name = spec.split(":")
            srv_type = getattr(srv, type_name)
            client = ros_node.create_client(srv_type, name)
            for field, value in extremes(srv_type.Request):
                req = srv_type.Request()
                setattr(req, field, value)
                res = call_service(ros_node, client, req, timeout=30)
                assert isinstance(res.message, str) and res.message, (name, field, value)
                recording_token = getattr(res, "recording_token", "") or recording_token   # (a start that succeeded)
                if isinstance(value, float) and not math.isfinite(value):
                    assert not res.success and "finite" in res.message, (name, field, value, res.message)
                answered += 1
            assert p.alive(), f"{exe} died on {name}:\n{p.output()[-3000:]}"
    assert answered > 60
    seg = ros_node.create_client(srv.SegmentDemonstrations, "/lfd/segment")
    res = call_service(ros_node, seg, srv.SegmentDemonstrations.Request(bag_paths=[str(PP)], seed=-12345), 30)
    assert not res.success and "seed must lie in 0 .. 9223372036854775807 or -1" in res.message
    res = call_service(ros_node, seg, srv.SegmentDemonstrations.Request(bag_paths=[str(PP)], chains=1, iterations=2**32 - 1), 30)
    assert not res.success and "iterations must lie in 1 .. 1000000" in res.message
    rec = ros_node.create_client(srv.StartRecording, "/lfd/start_recording")
    res = call_service(ros_node, rec, srv.StartRecording.Request(demo_id="../../../elsewhere/x"), 30)
    assert not res.success and "demo_id '../../../elsewhere/x' is not a safe name" in res.message
    # (ends the recording one of the extremes above started: only with its token)
    call_service(ros_node, ros_node.create_client(srv.StopRecording, "/lfd/stop_recording"),
                 srv.StopRecording.Request(recording_token=recording_token), 30)
    assert not (tmp_path.parent / "elsewhere").exists() and not (tmp_path / "elsewhere").exists()
    replay = ros_node.create_client(srv.Replay, "/lfd/replay")
    res = call_service(ros_node, replay, srv.Replay.Request(model_dir=str(tmp_path / "no_model"), method="wrong"), 30)
    assert not res.success and "unknown method 'wrong'" in res.message
    # demonstrations with wrong dimensions, too short, a garbage bag; objects the scene does not have
    import re

    short, wrong = short_and_malformed_messages()
    m, match = wrong["joint positions"]
    res = call_service(ros_node, seg, srv.SegmentDemonstrations.Request(demonstrations=[m]), 30)
    assert not res.success and re.search(match, res.message), res.message
    res = call_service(ros_node, seg, srv.SegmentDemonstrations.Request(demonstrations=[short]), 30)
    assert not res.success and "demonstration 'short' has 2 steps; at least 5 are needed" in res.message, res.message
    res = call_service(ros_node, seg, srv.SegmentDemonstrations.Request(bag_paths=[str(bad_bags / "garbage")]), 30)
    assert not res.success and "cannot read bag" in res.message, res.message
    deadline = time.monotonic() + 30
    while True:   # (on a loaded machine the recorder may not have the bridge's first joint state yet)
        res = call_service(ros_node, rec, srv.StartRecording.Request(task_name="pick_and_place", required_objects=["ghost"]), 30)
        if "no /joint_states received yet" not in res.message or time.monotonic() > deadline:
            break
        time.sleep(0.5)
    assert not res.success and "task objects ['ghost'] have not been seen" in res.message and "ghost: not detected" in res.message, res.message
    from lfd_msgs.msg import SceneObject

    reset = ros_node.create_client(srv.ResetScene, "/lfd/reset_scene")
    deadline = time.monotonic() + 20
    while True:   # (the bridge may not have the recorder's "idle" after the stop above yet)
        res = call_service(ros_node, reset, srv.ResetScene.Request(objects=[SceneObject(object_id="ghost")]), 30)
        if "the recorder is recording" not in res.message or time.monotonic() > deadline:
            break
        time.sleep(0.5)
    assert not res.success and "has no object 'ghost' (objects: red_block, green_block)" in res.message, res.message
    assert all(p.alive() for p in procs)
    for p in procs:   # all at once (the fixture then finds them stopped)
        os.killpg(p.proc.pid, signal.SIGINT)
    for p in procs:
        p.proc.wait(15)


def test_lfd_record_stops_waiting_when_a_node_dies(ros_node):
    """`lfd record` waits on a service answer only while its nodes live: a dead node (or the
    recorder's fault) ends the wait at once with the reason, not after the service time-out."""
    from rclpy.task import Future

    from lfd_sim_bridge.record_cli import RecordingFault, _call

    class NeverAnswers:
        srv_name = "/lfd/run_teacher"

        def wait_for_service(self, timeout_sec):
            return True

        def call_async(self, request):
            return Future()

    calls = []

    def watch():
        calls.append(1)
        return "sim_bridge_node died (exit status -9)" if len(calls) > 3 else None

    import time

    t0 = time.monotonic()
    with pytest.raises(RecordingFault, match=r"sim_bridge_node died \(exit status -9\)"):
        _call(ros_node, NeverAnswers(), None, timeout=600, watch=watch)
    assert time.monotonic() - t0 < 60   # (the answer would have been waited for 600 s)
    with pytest.raises(RuntimeError, match="did not answer within 0 s"):
        _call(ros_node, NeverAnswers(), None, timeout=0.2, watch=lambda: None)


def test_lfd_record_interrupted_stops_its_recording_with_its_token(ros_node, tmp_path):
    """What `lfd record` does on Ctrl-C / SIGTERM while it records (record_cli._stop_on_interrupt),
    against fake services: during the teacher's run it halts the robot, stops the recording with
    its token and marks the closed bag interrupted; after the teacher's run the bag is complete and
    not marked; a start whose answer was still on its way is waited for and its recording stopped;
    an unanswered start is said, with how to close what it may have started."""
    import shutil

    from rclpy.task import Future

    from lfd_data import DataError, bags
    from lfd_msgs.srv import StartRecording, StopRecording

    from lfd_sim_bridge.record_cli import _stop_on_interrupt

    class Fake:
        def __init__(self, name, answer):
            self.srv_name, self.answer, self.requests = name, answer, []

        def wait_for_service(self, timeout_sec):
            return True

        def call_async(self, request):
            self.requests.append(request)
            fut = Future()
            fut.set_result(self.answer(request))
            return fut

    def stop_answer(request):
        return StopRecording.Response(success=request.recording_token == "tok", bag_path=str(bag),
                                      message="recorded 'pp_01': 12 steps" if request.recording_token == "tok" else "refused")

    from std_srvs.srv import Trigger

    for during in (True, False):
        bag = tmp_path / str(during) / "pp_01"
        bag.parent.mkdir()
        shutil.copytree(PP / "pp_01", bag)
        halt, stop = Fake("/lfd/stop", lambda r: Trigger.Response(success=True)), Fake("/lfd/stop_recording", stop_answer)
        said = _stop_on_interrupt(ros_node, {"token": "tok", "demo_id": "pp_01", "teacher": during}, halt, stop, "terminated")
        assert [r.recording_token for r in stop.requests] == ["tok"] and len(halt.requests) == int(during)
        custom = bags.bag_custom_data(bag)
        if during:
            assert said == ("pp_01: recorded 'pp_01': 12 steps; marked interrupted (lfd record was terminated during the "
                            "teacher's run; the demonstration ends there)"), said
            assert custom[bags.INTERRUPTED_KEY] == "lfd record was terminated during the teacher's run; the demonstration ends there"
        else:
            assert said.startswith("pp_01: the teacher had finished; the bag is complete") and bags.INTERRUPTED_KEY not in custom
    answered = Future()
    answered.set_result(StartRecording.Response(success=True, recording_token="tok", bag_path=str(bag)))
    stop = Fake("/lfd/stop_recording", stop_answer)
    said = _stop_on_interrupt(ros_node, {"start": answered, "demo_id": "pp_01"}, None, stop, "interrupted")
    assert [r.recording_token for r in stop.requests] == ["tok"] and said.startswith("pp_01: the teacher had finished"), said
    said = _stop_on_interrupt(ros_node, {"start": Future(), "demo_id": "pp_01"}, None, None, "interrupted", start_wait=0.3)
    assert said.startswith("the start of a recording was not answered") and "/lfd/recorder/close_orphaned" in said, said
    assert _stop_on_interrupt(ros_node, {"demo_id": "pp_01"}, None, None, "interrupted") == ""   # (its start was refused)
    (bag / "metadata.yaml").write_text((bag / "metadata.yaml").read_text().replace("lfd.state: complete", "lfd.state: recording"))
    with pytest.raises(DataError, match="is still being recorded"):
        bags.mark_interrupted(bag, "x")


@pytest.mark.parametrize("command, how", [("learn", "ctrl-c"), ("learn", "sigterm"), ("segment", "sigterm")])
def test_ctrl_c_during_lfd_learn_says_interrupted_and_writes_nothing(tmp_path, command, how):
    """Ctrl-C (SIGINT to the command's process group, as a terminal sends it) while `lfd learn`
    works: one line 'lfd learn: interrupted', status 130, no traceback, no model folder; SIGTERM
    to lfd alone (`kill PID`): 'terminated', 143, and no worker process of its chains is left."""
    import time

    out_path = tmp_path / ("m" if command == "learn" else "seg.json")
    proc = subprocess.Popen([str(ROOT / ".venv" / "bin" / "lfd"), command, str(PP), "--out", str(out_path),
                             "--chains", "2", "--iterations", "100000", "--jobs", "2"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))  # even if ours is ignored
    workers: set[int] = set()
    try:
        # Ctrl-C at any moment (while importing, loading the bags or sampling); SIGTERM, which
        # reaches lfd alone, once the chains' worker processes run
        t0 = time.monotonic()
        while time.monotonic() - t0 < (3 if how == "ctrl-c" else 60) and proc.poll() is None:
            workers |= {p for p, c in _children(proc.pid).items() if "multiprocessing.spawn" in c}
            if how == "sigterm" and len(workers) >= 2:
                time.sleep(0.5)
                break
            time.sleep(0.1)
        assert how == "ctrl-c" or len(workers) >= 2, (workers, proc.poll())
        if how == "ctrl-c":
            os.killpg(proc.pid, signal.SIGINT)
        else:
            proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    lines = [x for x in err.replace("\r", "\n").splitlines() if x.strip()]
    status, word = (130, "interrupted") if how == "ctrl-c" else (143, "terminated")
    assert proc.returncode == status and lines[-1] == f"lfd {command}: {word}", err
    assert "Traceback" not in err
    assert not out_path.exists() and not [p for p in tmp_path.iterdir() if p.name.startswith(".")]
    time.sleep(1.0)
    left = [p for p in workers if pathlib.Path(f"/proc/{p}").exists()
            and pathlib.Path(f"/proc/{p}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"]
    assert not left, f"worker processes left running: {left}"


def _children(pid: int) -> dict[int, str]:
    """{pid: command line} of the processes whose parent is ``pid``."""
    out = {}
    for stat in pathlib.Path("/proc").glob("[0-9]*/stat"):
        try:
            if int(stat.read_text().rsplit(")", 1)[1].split()[1]) == pid:
                out[int(stat.parent.name)] = (stat.parent / "cmdline").read_bytes().replace(b"\0", b" ").decode()
        except (OSError, IndexError, ValueError):
            pass   # (ended meanwhile)
    return out



def _processes_in(folder: pathlib.Path) -> dict[int, str]:
    """{pid: command line} of the running processes (not zombies) whose working directory is
    ``folder`` (lfd demo starts every node of its graph in its --out folder)."""
    out = {}
    for proc in pathlib.Path("/proc").glob("[0-9]*"):
        try:
            if pathlib.Path(os.readlink(proc / "cwd")) != folder or (proc / "stat").read_text().rsplit(")", 1)[1].split()[0] == "Z":
                continue
            out[int(proc.name)] = (proc / "cmdline").read_bytes().replace(b"\0", b" ").decode()
        except (OSError, IndexError, ValueError):
            pass   # (ended meanwhile, or not ours)
    return out


def _terminate_and_reap(proc: subprocess.Popen, folder: pathlib.Path, how: str = "sigterm") -> tuple[str, dict[int, str]]:
    """SIGTERM ``proc`` (an lfd command whose nodes run in ``folder``; ``how`` "ctrl-c": SIGINT to
    its process group, as a terminal sends it), wait for it; returns its stderr and the processes
    still running in ``folder`` 5 s after it ended (a node reparented to init may still be ending).
    Whatever is left is SIGKILLed, so no test leaves one for the next."""
    survivors: dict[int, str] = {}
    err = ""
    try:
        if how == "ctrl-c":
            os.killpg(proc.pid, signal.SIGINT)
        else:
            proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=60)   # (each node: SIGINT, SIGKILL after 10 s)
        t_exit = time.monotonic()
        survivors = _processes_in(folder)
        while survivors and time.monotonic() - t_exit < 5.0:
            time.sleep(0.1)
            survivors = _processes_in(folder)
    finally:
        _reap(proc, folder)
    return err, survivors


def _reap(proc: subprocess.Popen, folder: pathlib.Path) -> None:
    """Kill ``proc`` if it still runs and every process left in ``folder``."""
    if proc.poll() is None:
        proc.kill()
        proc.wait()
    for p in _processes_in(folder):
        os.killpg(p, signal.SIGKILL)


GRAPH = ("sim_bridge_node", "demo_recorder_node", "dmp_planner_node", "segmentation_node", "frame_detection_node",
         "fsa_node", "learning_node", "executive_node")


@pytest.mark.integration
@pytest.mark.parametrize("when", ["while the graph comes up", "while it learns"])
def test_sigterm_stops_lfd_demo_and_every_node_it_started(tmp_path, when):
    """`kill PID` (SIGTERM to lfd alone, not to its process group; each node runs in a session of
    its own) is a Ctrl-C: one line 'lfd demo: terminated', status 143, no traceback, and no node
    process of its graph left running 5 s after it has exited. Once as soon as its first node runs
    (the graph half up), once while the learning node learns (the whole graph up)."""
    out_dir = tmp_path / "d"
    proc = subprocess.Popen([str(ROOT / ".venv" / "bin" / "lfd"), "demo", "--out", str(out_dir),
                             "--chains", "1", "--iterations", "100000"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True, env=dict(os.environ))
    nodes: dict[int, str] = {}
    try:
        deadline = time.monotonic() + 120
        if when == "while it learns":
            for line in proc.stdout:   # printed once every node answers over DDS
                if line.startswith("learning from") or time.monotonic() > deadline:
                    break
        while time.monotonic() < deadline and proc.poll() is None:
            nodes = {p: c for p, c in _processes_in(out_dir).items() if any(exe in c for exe in GRAPH)}
            if nodes if when == "while the graph comes up" else all(any(e in c for c in nodes.values()) for e in GRAPH):
                break
            time.sleep(0.05)
        assert proc.poll() is None and nodes, f"lfd demo ended or started no node ({proc.poll()}): {proc.stderr.read()}"
    except BaseException:
        _reap(proc, out_dir)
        raise
    err, survivors = _terminate_and_reap(proc, out_dir)
    assert not survivors, f"node processes left running {when}: {sorted(survivors.values())}"
    lines = [x for x in err.splitlines() if x.strip()]
    assert proc.returncode == 143 and lines and lines[-1] == "lfd demo: terminated", err
    assert "Traceback" not in err, err
    if when == "while it learns":
        assert len(nodes) == len(GRAPH), nodes


@pytest.mark.integration
@pytest.mark.parametrize("how", ["sigterm", "ctrl-c"])
def test_sigterm_during_lfd_record_stops_its_nodes_and_keeps_the_bag(tmp_path, how):
    """`kill PID` (or Ctrl-C) while `lfd record` records: it stops the robot and its recording
    (with its token) on the way out, so the bag recorded so far is complete (no `lfd bag repair`),
    with its demonstration, and marked interrupted (`lfd bag check` fails it); its sim bridge and
    recorder (started in sessions of their own, in lfd's working folder) are stopped, one line 'lfd
    record: terminated' (143; Ctrl-C: 'interrupted', 130) last."""
    cfg = tmp_path / "configs.yaml"
    cfg.write_text("scene: pick_and_place\nconfigurations:\n"
                   "  - red_block: {position: [0.58, 0.27]}\n    green_block: {position: [0.68, 0.00]}\n")
    work = tmp_path / "cwd"
    work.mkdir()
    out = tmp_path / "out"
    proc = subprocess.Popen([str(ROOT / ".venv" / "bin" / "lfd"), "record", "--task", "pick_and_place", "--configurations",
                             str(cfg), "--out", str(out), "--ground-truth-fiducials", "--real-time-factor", "1",
                             "--domain-id", os.environ["ROS_DOMAIN_ID"]], cwd=str(work),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    nodes: dict[int, str] = {}
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and proc.poll() is None:   # until the recording has written its bag
            nodes.update({p: c for p, c in _processes_in(work).items() if p != proc.pid})   # (lfd runs there too)
            if (out / "pp_01").is_dir() and list((out / "pp_01").glob("*.mcap")):
                break
            time.sleep(0.1)
        assert proc.poll() is None and len(nodes) == 2, f"lfd record ended or started no node ({proc.poll()}): {nodes}"
        time.sleep(2.0)   # (the teacher moves)
    except BaseException:
        _reap(proc, work)
        raise
    err, survivors = _terminate_and_reap(proc, work, how)
    assert not survivors, f"node processes left running: {sorted(survivors.values())}"
    lines = [x for x in err.splitlines() if x.strip()]
    status, word = (143, "terminated") if how == "sigterm" else (130, "interrupted")
    assert proc.returncode == status and lines and lines[-1] == f"lfd record: {word}", err
    assert "Traceback" not in err, err
    from lfd_data import bags

    from lfd_sim_bridge import bag_cli

    custom = bags.bag_custom_data(out / "pp_01")
    assert custom[bags.STATE_KEY] == bags.STATE_COMPLETE, custom   # closed by the recorder: nothing to repair
    assert custom[bags.INTERRUPTED_KEY] == f"lfd record was {word} during the teacher's run; the demonstration ends there"
    assert "pp_01: recorded 'pp_01'" in err and "marked interrupted" in err, err
    assert bag_cli.check([out / "pp_01"]) == 1   # (interrupted)
    d = bags.read_demonstration(out / "pp_01")
    assert d.num_steps >= 10 and sum(1 for m in bags.iter_messages(out / "pp_01") if m[0] == "/joint_states") > 10   # kept


def test_a_signal_that_lands_while_a_node_process_starts_waits_until_it_can_be_stopped(tmp_path, monkeypatch):
    """SIGTERM between a node's fork and its registration (inside Popen) would leave that node
    running unknown to stop_all: the handler's exception is raised only once it is registered."""
    from lfd_executive import cli, processes

    exe = tmp_path / "lib" / "fake_pkg" / "fake_node"
    exe.parent.mkdir(parents=True)
    exe.write_text("#!/bin/sh\nexec sleep 60\n")
    exe.chmod(0o755)
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(tmp_path))
    real_popen, forked = subprocess.Popen, []

    def popen(*args, **kwargs):
        proc = real_popen(*args, **kwargs)
        forked.append(proc)
        cli._on_sigterm(signal.SIGTERM, None)   # the signal lands after the fork, before Popen returns
        return proc

    monkeypatch.setattr(processes.subprocess, "Popen", popen)
    before = processes.live_processes()
    previous = signal.getsignal(signal.SIGTERM)
    try:
        with pytest.raises(cli.Terminated):
            processes.NodeProcess("fake_pkg", "fake_node", log_dir=tmp_path / "logs")
        started = [p for p in processes.live_processes() if p not in before]
        assert [p.executable for p in started] == ["fake_node"] and started[0].alive()
        assert processes.stop_all(only=lambda p: p in started) == ["fake_node"]
        assert not started[0].alive() and started[0] not in processes.live_processes()
    finally:
        signal.signal(signal.SIGTERM, previous)
        for p in processes.live_processes():
            if p not in before:
                p.stop(timeout=1)
        for proc in forked:   # (one the registry lost)
            if proc.poll() is None:
                proc.kill()
                proc.wait()


def test_sigterm_on_lfd_test_lets_pytest_stop_the_nodes_its_tests_started(tmp_path):
    """`kill PID` on `lfd test`: pytest (its child) gets a SIGINT and the time to tear its fixtures
    down, so a node process a running test started is stopped; 'lfd test: terminated', 143."""
    exe = tmp_path / "lib" / "fake_pkg" / "fake_node"
    exe.parent.mkdir(parents=True)
    exe.write_text("#!/bin/sh\nexec sleep 120\n")
    exe.chmod(0o755)
    (tmp_path / "test_slow.py").write_text(
        "import time\n\nimport pytest\n\nfrom lfd_executive.processes import NodeProcess\n\n\n"
        "@pytest.fixture\ndef node(tmp_path):\n    p = NodeProcess('fake_pkg', 'fake_node', log_dir=tmp_path)\n"
        f"    print('node', p.proc.pid, flush=True)\n    yield p\n    p.stop(timeout=5)\n\n\n"
        "def test_slow(node):\n    time.sleep(120)\n")
    env = {**os.environ, "AMENT_PREFIX_PATH": str(tmp_path)}
    proc = subprocess.Popen([str(ROOT / ".venv" / "bin" / "lfd"), "test", str(tmp_path / "test_slow.py"), "-s", "-q",
                             "-p", "no:cacheprovider", f"--rootdir={tmp_path}"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True, env=env)
    pid = None
    try:
        deadline = time.monotonic() + 60
        for line in proc.stdout:
            if line.startswith("node ") or time.monotonic() > deadline:
                pid = int(line.split()[1]) if line.startswith("node ") else None
                break
        assert pid is not None and proc.poll() is None, proc.stderr.read() if proc.poll() is not None else "no node"
        time.sleep(0.5)   # (in the test's sleep)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=90)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        alive = pid is not None and pathlib.Path(f"/proc/{pid}").exists() and \
            pathlib.Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
        if alive:
            os.killpg(pid, signal.SIGKILL)
    assert not alive, "the node process the test started was left running"
    lines = [x for x in err.splitlines() if x.strip()]
    assert proc.returncode == 143 and lines and lines[-1] == "lfd test: terminated", err


class _LossyClient:
    """A service client whose first ``lost`` requests are answered by nobody (the response Fast DDS
    drops when the server has not matched the client's reader yet); later copies are answered."""

    srv_name = "/lossy"

    def __init__(self, lost: int):
        self.lost, self.sent = lost, 0

    def wait_for_service(self, timeout_sec=None):
        return True

    def call_async(self, request):
        from rclpy.task import Future

        self.sent += 1
        f = Future()
        if self.sent > self.lost:
            f.set_result(f"answer to copy {self.sent}")
        return f


def test_call_service_resends_an_idempotent_request_whose_answer_was_lost(ros_node):
    from lfd_executive.processes import call_service

    client = _LossyClient(lost=2)
    assert call_service(ros_node, client, object(), timeout=10, resend_after=0.2) == "answer to copy 3"
    with pytest.raises(TimeoutError, match="did not answer in 1 s"):
        call_service(ros_node, _LossyClient(lost=1), object(), timeout=1)     # without resend_after: one copy only
    with pytest.raises(TimeoutError, match=r"\(\d+ copies sent\)"):
        call_service(ros_node, _LossyClient(lost=100), object(), timeout=1, resend_after=0.3)
