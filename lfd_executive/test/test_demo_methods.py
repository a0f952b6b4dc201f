"""``lfd demo --method`` / ``--compare-methods``: the argument paths of the main job, without its graph.

The graph (node processes over DDS) and the simulator's ground truth are replaced by a fake robot
that remembers the scene each trial's reset put up and the method each /lfd/replay request asked
for, and stacks the blocks only for one method: so the report shows, per method, the results of
the replays that method was asked for. The trial loop, the reachability check (the teacher's IK),
the physical judge and the report are lfd demo's own. The real replay of every method is tested
in-process in test_replay_offline.py and over DDS in tests/test_end_to_end.py.
"""
from __future__ import annotations

import argparse
import json

import numpy as np
import pytest

from lfd_executive import demo
from lfd_executive.replay import METHODS

CONFIGURATIONS = """scene: pick_and_place
configurations:
  - red_block: {position: [0.58, 0.27], yaw_deg: 10}
    green_block: {position: [0.68, 0.00]}
  - red_block: {position: [0.56, 0.34], yaw_deg: 5}
    green_block: {position: [0.70, 0.06], yaw_deg: -20}
"""


class FakeRobot:
    """What lfd demo's Graph and GroundTruth are to run(): reset, replay (blocks stacked only for
    ``stacks_for``), ground truth in the torso frame as /fiducials/ground_truth has it."""

    def __init__(self, stacks_for: str) -> None:
        from lfd_sim_bridge.kinematics import Pr2Kinematics
        from lfd_sim_bridge.scene import load_scene

        self.stacks_for, self.scene, self.kin = stacks_for, load_scene("pick_and_place"), Pr2Kinematics()
        self.world: dict[str, np.ndarray] = {}
        self.replays: list[tuple[str, dict]] = []   # (method, the scene it was asked in)
        self.closed = 0
        self.node = object()

    # -- demo.Graph ------------------------------------------------------------------------
    def graph(self, out, scene, gui, bridge=None, learning=None):
        assert scene == "pick_and_place" and not gui
        return self

    def call(self, srv_type, name, request, timeout):
        from lfd_msgs.srv import Replay, ResetScene

        from lfd_data.conversions import pose_from_msg

        if name == "/lfd/reset_scene":
            self.world = {o.object_id: pose_from_msg(o.pose) for o in request.objects}
            return ResetScene.Response(success=True, message="reset")
        assert name == "/lfd/replay" and srv_type is Replay, name
        self.replays.append((request.method, {k: tuple(np.round(v[:2], 3)) for k, v in self.world.items()}))
        if request.method == self.stacks_for:
            red, green = self.scene.object("red_block"), self.scene.object("green_block")
            on_top = self.world["green_block"].copy()
            on_top[2] += green.half_height + red.half_height
            self.world["red_block"] = on_top
        return Replay.Response(success=True, message="reached END")

    def close(self) -> None:
        self.closed += 1

    # -- demo.GroundTruth ------------------------------------------------------------------
    def ground_truth(self, node):
        return self

    def start_trace(self) -> None:
        pass

    def stop_trace(self) -> list:
        return []

    def fresh(self, node, settle: float = 1.0) -> dict[str, np.ndarray]:
        from lfd_data.geometry import pose_compose, pose_inverse

        torso = pose_compose(self.scene.robot.base, self.kin.torso_pose_in_base(self.scene.robot.torso_lift))
        return {k: pose_compose(pose_inverse(torso), p) for k, p in self.world.items()}


_REACHABLE: dict = {}
_real_reachable = demo.reachable


def reachable_once(task, scene, kinematics):
    """demo.reachable (the teacher plans the task with IK, about 1 s), once per configuration."""
    key = (task, tuple((o.id, tuple(np.round(o.pose, 6))) for o in scene.objects))
    if key not in _REACHABLE:
        _REACHABLE[key] = _real_reachable(task, scene, kinematics)
    return _REACHABLE[key]


@pytest.fixture
def setup(tmp_path, monkeypatch):
    """run(argv, stacks_for) -> (status, report.json, report.md, the fake robot), with an existing model."""
    (tmp_path / "m").mkdir()
    (tmp_path / "m" / "model.json").write_text("{}")   # (the fake executive never loads it)
    (tmp_path / "configs.yaml").write_text(CONFIGURATIONS)

    def run(argv, stacks_for):
        robot = FakeRobot(stacks_for)
        monkeypatch.setattr(demo, "Graph", robot.graph)
        monkeypatch.setattr(demo, "GroundTruth", robot.ground_truth)
        monkeypatch.setattr(demo, "reachable", reachable_once)
        p = argparse.ArgumentParser()
        demo.add_arguments(p)
        out = tmp_path / f"out_{len(list(tmp_path.glob('out_*')))}"
        args = p.parse_args(["--out", str(out), "--model", str(tmp_path / "m"),
                             "--configurations", str(tmp_path / "configs.yaml"), *argv])
        status = demo.run(args)
        return status, json.loads((out / "report.json").read_text()), (out / "report.md").read_text(), robot

    return run


@pytest.mark.parametrize("method", METHODS)
def test_the_method_asked_for_is_the_one_replayed_and_reported(setup, method):
    status, report, md, robot = setup(["--method", method], stacks_for=method)
    assert [m for m, _ in robot.replays] == [method, method] and robot.closed == 1
    assert [t["method"] for t in report["trials"]] == [method, method] and report["method"] == method
    assert report["successes"] == 2 and status == 0 and "comparison" not in report
    assert f"- method: **{method}**" in md and "Sequencing methods on the same trials" not in md
    other = next(m for m in METHODS if m != method)   # the same replays asked with another method fail here
    status, report, _, robot = setup(["--method", other], stacks_for=method)
    assert [m for m, _ in robot.replays] == [other, other]
    assert report["successes"] == 0 and status == 3
    assert all("red block not on the green block" in t["detail"] for t in report["trials"]), report["trials"]


def test_compare_methods_replays_every_method_on_the_same_trials_and_reports_each(setup):
    """--method asm --compare-methods: asm first on both trials, then each other method on the
    same two configurations; the report's comparison has the four methods, each with its own
    replays' results (only fsa-basic's stack the blocks here), and the exit status is asm's."""
    status, report, md, robot = setup(["--method", "asm", "--compare-methods"], stacks_for="fsa-basic")
    order = ["asm"] + [m for m in METHODS if m != "asm"]
    assert [m for m, _ in robot.replays] == [m for m in order for _ in range(2)]
    scenes = [s for _, s in robot.replays]
    assert all(scenes[i] == scenes[i % 2] for i in range(len(scenes))), scenes   # the same two configurations
    assert scenes[0] != scenes[1]
    assert report["method"] == "asm" and [t["method"] for t in report["trials"]] == ["asm", "asm"]
    assert report["comparison"] == {m: {"successes": 2 if m == "fsa-basic" else 0,
                                        "trials": [m == "fsa-basic"] * 2} for m in METHODS}
    assert list(report["comparison"]) == order and status == 3 and report["successes"] == 0
    for m in METHODS:
        row = f"| {m} | " + " | ".join(["success" if m == "fsa-basic" else "failure"] * 2) + \
              f" | {2 if m == 'fsa-basic' else 0} / 2 |"
        assert row in md, md


def test_an_unknown_method_is_refused_before_anything_runs(tmp_path, capsys, monkeypatch):
    from lfd_executive.cli import main

    def no_graph(*a, **k):
        raise AssertionError("the graph was started")

    monkeypatch.setattr(demo, "Graph", no_graph)
    with pytest.raises(SystemExit) as exc:
        main(["demo", "--out", str(tmp_path / "d"), "--method", "fsa_split", "--compare-methods"])
    err = capsys.readouterr().err
    assert exc.value.code == 2 and "lfd demo: error: argument --method: invalid choice: 'fsa_split'" in err, err
    assert all(f"'{m}'" in err for m in METHODS), err   # the choices are named
    assert not (tmp_path / "d").exists()
