"""Benchmark of where the segmentation's chains run (lfd_segmentation.executors; issue 15).

1. ``compare``: the thesis-scale workload, the shipped pick-and-place bags (5 demonstrations), 10
   chains x 1000 sweeps, seed 0, once with the local executor (worker processes) and once on a Dask
   LocalCluster of as many worker processes, on this machine: wall time, the time to the first
   chain's first progress report (start-up), and whether the two segmentations are identical.
2. ``scale``: what one chain costs as the number of demonstrations grows (synthetic pick-and-place
   demonstrations, ground truth known, ~250 steps each): CPU seconds per
   sweep and the peak memory of a process running one chain, each size in a fresh process, for the
   plan of a 500-demonstration library in lfd_segmentation/README.md.

Usage (one heavy process at a time on a shared machine, so under nice):
    nice tools/with-overlay .venv/bin/python benchmarks/bench_executors.py compare [--iterations 1000]
    nice tools/with-overlay .venv/bin/python benchmarks/bench_executors.py scale [--sizes 10 25 50 100] [--sweeps 20]
"""
from __future__ import annotations

import argparse
import json
import os
import pathlib
import resource
import subprocess
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parent.parent


def compare(args) -> int:
    from lfd_data.bags import load_demonstrations
    from lfd_segmentation import SegmentationConfig, segment_demonstrations

    demos = load_demonstrations([str(ROOT / "bags" / "pick_and_place")])
    steps = sum(d.num_steps for d in demos)
    cfg = SegmentationConfig(chains=args.chains, iterations=args.iterations, seed=args.seed, jobs=args.jobs)
    print(f"{len(demos)} demonstrations ({steps} steps), {cfg.chains} chains x {cfg.iterations} sweeps, seed {cfg.seed}, "
          f"jobs {cfg.jobs or 'one per core'}; load average before: {os.getloadavg()[0]:.1f}", flush=True)
    out = {}
    for executor in args.executors:
        first = []
        t0 = time.monotonic()

        def progress(p, first=first, t0=t0):
            if not first:
                first.append(time.monotonic() - t0)

        cpu0 = [resource.getrusage(w) for w in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN)]
        seg = segment_demonstrations(demos, cfg.replace(executor=executor), progress=progress)
        wall = time.monotonic() - t0
        time.sleep(3.0)   # the closing workers (local pool, Dask nannies) are reaped, their CPU time counted
        # CPU time (user + system) of this process (client, Dask scheduler) and of its reaped children (the pool's
        # processes; the Dask nannies and their workers): robust to the other load on a shared machine
        cpu = [(u.ru_utime + u.ru_stime) - (v.ru_utime + v.ru_stime) for u, v in
               zip([resource.getrusage(w) for w in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN)], cpu0)]
        out[executor] = (seg, wall, first[0])
        print(f"{executor:6s}: {wall:7.1f} s wall, first progress after {first[0]:5.1f} s; CPU {cpu[0]:.1f} s here + "
              f"{cpu[1]:.1f} s in worker processes; {seg.num_motion_categories} categories, log likelihood "
              f"{seg.log_likelihood:.2f}; load average now {os.getloadavg()[0]:.1f}", flush=True)
    if len(out) == 2:
        (a, wa, _), (b, wb, _) = out["local"], out["dask"]
        from lfd_segmentation.executors import result_fingerprint
        same = result_fingerprint(a) == result_fingerprint(b)
        print(f"identical segmentations: {same}; dask - local: {wb - wa:+.1f} s ({100 * (wb - wa) / wa:+.1f} %)")
        return 0 if same else 1
    return 0


def _one_size(n: int, sweeps: int) -> dict:
    sys.path.insert(0, str(ROOT / "lfd_segmentation" / "test"))
    from seg_helpers import pick_and_place_demos

    from lfd_segmentation import SegmentationConfig, segment_demonstrations

    demos = pick_and_place_demos(n, seed=0)[0]
    cfg = SegmentationConfig(chains=1, iterations=sweeps, seed=0, jobs=1, progress_every=1)
    segment_demonstrations(demos[:2], cfg.replace(iterations=2))      # load the compiled kernels first
    times = []
    t = [time.perf_counter(), time.process_time()]

    def progress(p):
        times.append(time.process_time() - t[1])
    t = [time.perf_counter(), time.process_time()]
    seg = segment_demonstrations(demos, cfg, progress=progress)
    cpu = time.process_time() - t[1]
    return {"demonstrations": n, "steps": int(sum(d.num_steps for d in demos)), "sweeps": sweeps,
            "cpu_s_per_sweep": cpu / sweeps,
            "cpu_s_per_sweep_last_half": (times[-1] - times[len(times) // 2 - 1]) / (len(times) - len(times) // 2),
            "wall_s": time.perf_counter() - t[0], "modes": seg.num_motion_categories,
            "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0}


def scale(args) -> int:
    print(f"one chain, {args.sweeps} sweeps, each size in a fresh process (CPU time: robust to other load); "
          f"load average {os.getloadavg()[0]:.1f}", flush=True)
    for n in args.sizes:
        r = subprocess.run([sys.executable, __file__, "_one", str(n), str(args.sweeps)], capture_output=True, text=True)
        if r.returncode != 0:
            print(r.stderr[-2000:], file=sys.stderr)
            return 1
        res = json.loads(r.stdout.strip().splitlines()[-1])
        print(f"{res['demonstrations']:4d} demonstrations ({res['steps']:6d} steps): {res['cpu_s_per_sweep']:.3f} s CPU "
              f"per sweep ({res['cpu_s_per_sweep_last_half']:.3f} over the last half), {res['modes']} categories, "
              f"peak RSS {res['peak_rss_mb']:.0f} MB", flush=True)
    return 0


def main() -> int:
    if len(sys.argv) == 4 and sys.argv[1] == "_one":
        print(json.dumps(_one_size(int(sys.argv[2]), int(sys.argv[3]))))
        return 0
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="what", required=True)
    c = sub.add_parser("compare")
    c.add_argument("--chains", type=int, default=10)
    c.add_argument("--iterations", type=int, default=1000)
    c.add_argument("--seed", type=int, default=0)
    c.add_argument("--jobs", type=int, default=0)
    c.add_argument("--executors", nargs="+", default=["local", "dask"], choices=["local", "dask"])
    s = sub.add_parser("scale")
    s.add_argument("--sizes", type=int, nargs="+", default=[10, 25, 50, 100])
    s.add_argument("--sweeps", type=int, default=20)
    args = p.parse_args()
    return compare(args) if args.what == "compare" else scale(args)


if __name__ == "__main__":
    sys.exit(main())
