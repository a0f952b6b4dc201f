"""Benchmark of the BP-AR-HMM segmentation (lfd_segmentation).

1. The thesis-scale workload end to end: 7 demonstrations x 250 steps x 8 dimensions (smooth
   pick-and-place-like robot data), 10 chains x 1000 sweeps, chains in parallel worker processes
   (target: <= 30 s wall on a 2-core machine).
2. The hot loop: forward filtering (the marginal likelihood behind every feature proposal) in the
   compiled kernel against a plain NumPy implementation of the same pass, measured in this run,
   and what that means per sweep.

Usage: tools/with-overlay python benchmarks/bench_segmentation.py [--chains 10] [--iterations 1000] [--jobs 0]
"""
from __future__ import annotations

import argparse
import os
import resource
import time

import numpy as np


def numpy_forward_log_marginal(LL, eta, feats, starts):
    """Plain NumPy forward filtering (vectorised over modes, a Python loop over time steps)."""
    P = eta[np.ix_(feats, feats)]
    P = P / P.sum(axis=1, keepdims=True)
    L = LL[feats]
    c = L.max(axis=0)
    lik = np.exp(L - c)
    nf = len(feats)
    start = np.zeros(L.shape[1], bool)
    start[starts] = True
    total = 0.0
    alpha = None
    for t in range(L.shape[1]):
        new = (np.full(nf, 1.0 / nf) if start[t] else alpha @ P) * lik[:, t]
        z = new.sum()
        alpha = new / z
        total += np.log(z) + c[t]
    return total + 0.0


def hot_loop(reps: int = 300):
    from lfd_segmentation import kernels
    rng = np.random.default_rng(0)
    T, K = 250, 12
    LL = rng.normal(-10, 3, size=(K, T))
    eta = rng.gamma(1.0, size=(K, K)) + 100 * np.eye(K)
    feats = np.array([0, 2, 3, 5, 7, 9], np.int64)
    starts = np.array([0], np.int64)
    a = kernels.forward_log_marginal(LL, eta, feats, len(feats), starts)
    b = numpy_forward_log_marginal(LL, eta, feats, starts)
    assert abs(a - b) < 1e-8 * abs(b), (a, b)
    def best(fn, n, repeats=7):
        """Best of several timed repeats (robust to other processes on a shared machine)."""
        out = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            for _ in range(n):
                fn()
            out.append((time.perf_counter() - t0) / n)
        return min(out)

    t_nb = best(lambda: kernels.forward_log_marginal(LL, eta, feats, len(feats), starts), reps)
    t_np = best(lambda: numpy_forward_log_marginal(LL, eta, feats, starts), max(10, reps // 10))
    # the scaled pass used inside the shared-feature kernel (likelihoods exponentiated once per sequence)
    f = np.zeros(K, np.int64)
    f[feats] = 1
    counts = np.full(K, 3, np.int64)
    movable = np.ones(K, bool)
    t_kernel = best(lambda: kernels.sample_shared_features(LL, eta, f.copy(), counts.copy(), 7, movable, starts,
                                                           np.full(K, 1e9), a, False), reps // 10)
    return t_nb, t_np, t_kernel, K


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--chains", type=int, default=10)
    ap.add_argument("--iterations", type=int, default=1000)
    ap.add_argument("--jobs", type=int, default=0)
    ap.add_argument("--demos", type=int, default=7)
    args = ap.parse_args()

    from lfd_segmentation import SegmentationConfig, fit, hamming_distance
    from lfd_segmentation.synthetic import smooth_pick_and_place

    ncpu = len(os.sched_getaffinity(0))
    print(f"machine: {ncpu} CPU core(s) usable, load average {os.getloadavg()[0]:.2f}")
    data = [smooth_pick_and_place(seed=i, steps_per_skill=(48, 52)) for i in range(args.demos)]
    Ys = [d[0] for d in data]
    truth = [d[1] for d in data]
    print(f"workload: {len(Ys)} demonstrations x {[len(y) for y in Ys]} steps x {Ys[0].shape[1]} dims, "
          f"{args.chains} chains x {args.iterations} sweeps")

    # warm the numba cache in this process (as a worker would find it on disk)
    fit(Ys[:2], SegmentationConfig(chains=1, iterations=2, jobs=1))

    # single-chain in-process timing of a sweep
    it1 = min(200, args.iterations)
    t0 = time.perf_counter()
    fit(Ys, SegmentationConfig(chains=1, iterations=it1, jobs=1, seed=1))
    sweep_ms = 1000 * (time.perf_counter() - t0) / it1
    print(f"one chain in this process: {sweep_ms:.2f} ms per sweep ({it1} sweeps)")

    cfg = SegmentationConfig(chains=args.chains, iterations=args.iterations, jobs=args.jobs, seed=0)
    ru0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    c0 = time.process_time()
    t0 = time.perf_counter()
    res = fit(Ys, cfg)
    wall = time.perf_counter() - t0
    ru1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (ru1.ru_utime - ru0.ru_utime) + (ru1.ru_stime - ru0.ru_stime) + (time.process_time() - c0)
    nseg = [int(np.sum(np.diff(l) != 0) + 1) for l in res.sequence_labels]
    print(f"END TO END: {wall:.1f} s wall (target <= 30 s on 2 cores), {cpu:.1f} s CPU in all processes, "
          f"{1000 * cpu / (args.chains * args.iterations):.2f} ms CPU per sweep")
    print(f"  kept chain {res.best_chain} (log likelihood {res.log_likelihood:.1f}), {res.num_modes} motion categories, "
          f"segments per demo {nseg}, Hamming vs the scripted skills {hamming_distance(truth, res.sequence_labels):.3f}")
    print(f"  chain seeds/log likelihoods: {[(c.seed % 10000, round(c.log_likelihood, 1)) for c in res.chains]}")

    t_nb, t_np, t_kernel, K = hot_loop()
    print(f"HOT LOOP (forward filtering, T=250, 6 active modes; best of 7 repeats): numba {1e6 * t_nb:.1f} us, plain NumPy "
          f"{1e6 * t_np:.1f} us per pass -> numba is {t_np / t_nb:.0f}x faster")
    per_sweep_passes = args.demos * (K + 2)
    print(f"  per sweep ({args.demos} demos x ~{K + 2} forward passes): numba {1e3 * per_sweep_passes * t_nb:.2f} ms, "
          f"NumPy {1e3 * per_sweep_passes * t_np:.2f} ms; the whole shared-feature kernel (one sequence, {K} proposals) "
          f"{1e6 * t_kernel:.0f} us")
    print(f"  thesis-scale hot loop alone with NumPy: {args.chains * args.iterations * per_sweep_passes * t_np / ncpu:.0f} s wall "
          f"on {ncpu} cores vs {args.chains * args.iterations * per_sweep_passes * t_nb / ncpu:.1f} s with numba")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
