#!/usr/bin/env python
"""Benchmark: learning through the stage nodes over DDS (learning_node) against in-process (``lfd learn``).

Both learn the same bags with the same settings and seed and write the model with its pictures:

- graph: segmentation_node, frame_detection_node, dmp_planner_node, fsa_node and learning_node
  as separate processes (their default parameters: segmentation_node runs the chains in worker
  processes, one per core), one ``/lfd/learn_task`` action goal; the time of every stage from
  the goal's feedback (relayed from the stage nodes);
- in-process: ``learn_task`` + ``write_model`` in this process (chains in worker processes too,
  ``jobs`` 0), the time of every stage from its progress callback.

Reported: wall time of each, per stage, and the overhead of the graph (graph - in-process, as a
percentage of the in-process time). The two models are compared file by file (they must be equal).

Run: ``tools/with-overlay python benchmarks/bench_learning_graph.py [--bags bags/pick_and_place]
[--chains 10 --iterations 1000 --seed 0] [--order graph-first|local-first]``
"""
from __future__ import annotations

import argparse
import json
import os
import pathlib
import random
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))

FILES = ("segmentation.json", "frames.json", "dmps.json", "fsa_basic.json", "fsa.json")


def _stage_times(marks: list[tuple[str, float]], end: float) -> dict[str, float]:
    out: dict[str, float] = {}
    for (stage, t0), (_, t1) in zip(marks, marks[1:] + [("end", end)]):
        out[stage] = out.get(stage, 0.0) + t1 - t0
    return out


def run_graph(bags, args, model_dir: pathlib.Path) -> tuple[float, dict, float]:
    import rclpy
    from rclpy.action import ActionClient

    from harness import NodeProcess
    from lfd_msgs.action import LearnTask

    os.environ.setdefault("ROS_DOMAIN_ID", str(random.SystemRandom().randrange(110, 200)))
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    from lfd_data.dds import use_lfd_profiles

    use_lfd_profiles()
    rclpy.init()
    node = rclpy.create_node("bench_learning_graph")
    t_start = time.monotonic()
    procs = [NodeProcess("lfd_segmentation", "segmentation_node"), NodeProcess("lfd_frames", "frame_detection_node"),
             NodeProcess("lfd_executive", "dmp_planner_node"), NodeProcess("lfd_fsa", "fsa_node"),
             NodeProcess("lfd_executive", "learning_node")]
    try:
        procs[2].wait_for(node, services=["/lfd/learn_dmp"], timeout=120)
        procs[4].wait_for(node, actions=["/lfd/learn_task"], timeout=120)
        startup = time.monotonic() - t_start
        ac = ActionClient(node, LearnTask, "/lfd/learn_task")
        ac.wait_for_server(timeout_sec=30)
        marks: list[tuple[str, float]] = []

        def feedback(f):
            stage = f.feedback.progress.stage
            if not marks or marks[-1][0] != stage:
                marks.append((stage, time.monotonic()))

        t0 = time.monotonic()
        fut = ac.send_goal_async(LearnTask.Goal(bag_paths=bags, model_dir=str(model_dir), overwrite=True, chains=args.chains,
                                                iterations=args.iterations, seed=args.seed), feedback_callback=feedback)
        rclpy.spin_until_future_complete(node, fut, timeout_sec=60)
        res = fut.result().get_result_async()
        rclpy.spin_until_future_complete(node, res, timeout_sec=7200)
        t1 = time.monotonic()
        if not res.result().result.success:
            raise SystemExit(f"graph learning failed: {res.result().result.message}")
        marks.insert(0, ("load", t0))
        return t1 - t0, _stage_times(marks, t1), startup
    finally:
        for p in procs:
            p.stop()
        node.destroy_node()
        rclpy.try_shutdown()


def run_local(bags, args, model_dir: pathlib.Path) -> tuple[float, dict]:
    from lfd_data.bags import load_demonstrations
    from lfd_segmentation.config import parameter_defaults

    from lfd_executive.learning import LearningConfig, learn_task, write_model

    marks: list[tuple[str, float]] = []

    def progress(p):
        if not marks or marks[-1][0] != p.stage:
            marks.append((p.stage, time.monotonic()))

    t0 = time.monotonic()
    marks.append(("load", t0))
    demos = load_demonstrations(bags)
    config = LearningConfig(chains=args.chains, iterations=args.iterations, seed=args.seed, segmentation=parameter_defaults())
    write_model(learn_task(demos, config, progress=progress), model_dir, overwrite=True, progress=progress)
    t1 = time.monotonic()
    return t1 - t0, _stage_times(marks, t1)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--bags", nargs="+", default=[str(ROOT / "bags" / "pick_and_place")])
    p.add_argument("--chains", type=int, default=10)
    p.add_argument("--iterations", type=int, default=1000)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--order", choices=("graph-first", "local-first"), default="graph-first")
    args = p.parse_args()
    bags = [str(pathlib.Path(b).resolve()) for b in args.bags]
    out = pathlib.Path(tempfile.mkdtemp(prefix="bench_learning_graph_"))
    results = {}
    for which in (("graph", "local") if args.order == "graph-first" else ("local", "graph")):
        if which == "graph":
            wall, stages, startup = run_graph(bags, args, out / "graph")
            results["graph"] = {"wall_s": wall, "stages_s": stages, "node_startup_s": startup}
        else:
            wall, stages = run_local(bags, args, out / "local")
            results["local"] = {"wall_s": wall, "stages_s": stages}
        print(f"{which}: {wall:.1f} s  " + ", ".join(f"{k} {v:.2f}" for k, v in results[which]["stages_s"].items()), flush=True)
    same = []
    for name in FILES:
        a, b = (json.loads((out / w / name).read_text()) for w in ("graph", "local"))
        if name == "segmentation.json":
            for x in (a, b):
                x["model"].pop("wall_time_s", None)
        same.append((name, a == b))
    g, loc = results["graph"]["wall_s"], results["local"]["wall_s"]
    print(f"overhead of the graph: {g - loc:+.1f} s = {100 * (g - loc) / loc:+.1f} % of the in-process {loc:.1f} s "
          f"({args.chains} chains x {args.iterations} sweeps, seed {args.seed}; node start-up {results['graph']['node_startup_s']:.1f} s "
          f"not counted)")
    print("same model files: " + ", ".join(f"{n} {'yes' if s else 'NO'}" for n, s in same))
    print(json.dumps(results, indent=1))
    return 0 if all(s for _, s in same) else 1


if __name__ == "__main__":
    sys.exit(main())
