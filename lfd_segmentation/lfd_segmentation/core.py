"""BP-AR-HMM segmentation: the array API (:func:`fit`) and the demonstration API
(:func:`segment_demonstrations`) (thesis Ch. 4.4.2, 4.5.2, 5.3.1).

Several chains run in parallel worker processes ('spawn' context, numba kernels cached on
disk, one thread each); every chain has its own seed derived from the master seed with
``numpy.random.SeedSequence``, so a result depends only on the seed, never on the number of
worker processes. The chain with the highest final log likelihood is kept; all chains'
summaries and traces are returned.
"""
from __future__ import annotations

import multiprocessing as mp
import os
import queue as queue_mod
import threading
import time
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

from lfd_data import (ARM_LEFT, ARM_NAMES, ARM_RIGHT, SEGMENTATION_MIN_STEPS, ChainSummary, DataError, DemoLabels,
                      Demonstration, Segmentation, segments_from_labels)
from lfd_data.geometry import quat_make_continuous
from lfd_segmentation.config import SegmentationConfig
from lfd_segmentation.preprocess import (Preprocessing, check_sequences, design, fit_preprocessing, labels_for_chunks,
                                         smooth)
from lfd_segmentation.sampler import ChainResult, FrozenModes, SegmentationCancelled, make_prior, run_chain

MODEL_FORMAT = "lfd.bp_ar_hmm"
MODEL_VERSION = 1


@dataclass
class SegmentationProgress:
    """Progress of one chain (sent every ``config.progress_every`` sweeps)."""

    chain: int
    iteration: int
    total_iterations: int
    log_likelihood: float
    num_modes: int
    arm: int = ARM_LEFT
    chains_done: int = 0
    total_chains: int = 1
    fraction: float = 0.0


@dataclass
class Problem:
    """One BP-AR-HMM model to fit (one arm): preprocessed VAR data plus what is needed to map back."""

    names: list
    seqs: list                        # SequenceData per modelled sequence
    seq_index: list                   # input sequence index of each modelled sequence
    n_inputs: int
    chunk_lengths: list               # per input sequence: chunk lengths
    d: int
    preprocessing: Preprocessing
    S0_diag: np.ndarray
    config: SegmentationConfig
    frozen: FrozenModes | None = None
    arm: int = ARM_LEFT


@dataclass
class FitResult:
    labels: list                      # per input sequence: per chunk, one label per step (np.int64)
    num_modes: int
    log_likelihood: float
    best_chain: int
    chains: list                      # ChainSummary per chain
    model: dict                       # JSON-able kept-chain state
    chain_results: list = field(default_factory=list)

    @property
    def sequence_labels(self) -> list:
        """Per input sequence, the labels of all its chunks concatenated."""
        return [np.concatenate(c) if len(c) else np.zeros(0, np.int64) for c in self.labels]


# ---------------------------------------------------------------------------------------------
# preparing a problem
# ---------------------------------------------------------------------------------------------

def prepare(chunks_per_seq: Sequence[Sequence[np.ndarray]], names: Sequence[str], config: SegmentationConfig,
            frozen: FrozenModes | None = None, preprocessing: Preprocessing | None = None,
            arm: int = ARM_LEFT, min_steps: int = SEGMENTATION_MIN_STEPS) -> Problem:
    """Validate, smooth, normalise (or use a library's ``preprocessing``) and build VAR designs."""
    config.check()
    names = list(names)
    chunks_per_seq = [[np.asarray(c) for c in cs] for cs in chunks_per_seq]
    d_raw = check_sequences(chunks_per_seq, names, min_steps=min_steps)
    chunks_per_seq = [[smooth(np.asarray(c, float), config.smoothing_radius) for c in cs] for cs in chunks_per_seq]
    if preprocessing is None:
        preprocessing = fit_preprocessing([c for cs in chunks_per_seq for c in cs], config.min_diff_std)
    elif len(preprocessing.mean) != d_raw:
        raise DataError(f"the skill library has {len(preprocessing.mean)} dimensions, the data {d_raw}")
    d = int(np.sum(preprocessing.keep))
    seqs, seq_index = [], []
    r = config.ar_order
    for i, cs in enumerate(chunks_per_seq):
        if not any(len(c) > r for c in cs):
            continue  # nothing to model (its steps get label -1)
        seqs.append(design([preprocessing.apply(c) for c in cs], r, config.affine))
        seq_index.append(i)
    if not seqs:
        raise DataError(f"no sequence is longer than the AR order {r}: {names}")
    diffs = np.vstack([np.diff(preprocessing.apply(c), axis=0) for cs in chunks_per_seq for c in cs if len(c) > 1])
    var = diffs.var(axis=0, ddof=1) if len(diffs) > 1 else np.ones(d)
    if frozen is not None and frozen.A.shape[1] != d:
        raise DataError(f"the skill library's modes have {frozen.A.shape[1]} dimensions, the preprocessed data {d}")
    S0_diag = np.maximum(var, 1e-2)
    return Problem(names, seqs, seq_index, len(chunks_per_seq), [[len(c) for c in cs] for cs in chunks_per_seq], d,
                   preprocessing, S0_diag, config, frozen, arm)


def chain_seeds(seed: int, n: int) -> list[int]:
    """Per-chain seeds derived from the master seed (reported in the result)."""
    ss = np.random.SeedSequence(int(seed) & ((1 << 63) - 1))
    return [int(c.generate_state(1, np.uint64)[0] >> np.uint64(1)) for c in ss.spawn(n)]


# ---------------------------------------------------------------------------------------------
# running chains (in this process or in worker processes)
# ---------------------------------------------------------------------------------------------

_progress_queue = None


def _init_worker(q) -> None:
    """Worker set-up: progress queue; Ctrl-C is the parent's business (it terminates the pool)."""
    import signal
    global _progress_queue
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _progress_queue = q


def _worker(task):
    task_id, seqs, d, cfg_dict, seed, S0_diag, frozen = task
    cfg = SegmentationConfig.from_dict(cfg_dict)
    q = _progress_queue

    def report(it, ll, k):
        if q is not None:
            q.put((task_id, it, ll, k))

    return task_id, run_chain(seqs, d, cfg, seed, S0_diag, frozen, report=report)


def _default_jobs(n_tasks: int) -> int:
    try:
        ncpu = len(os.sched_getaffinity(0))
    except AttributeError:
        ncpu = os.cpu_count() or 1
    return max(1, min(ncpu, n_tasks))


def run_problems(problems: list[Problem], config: SegmentationConfig, progress: Callable | None = None,
                 cancel: threading.Event | None = None) -> list[list[ChainResult]]:
    """Run ``config.chains`` chains of every problem; returns, per problem, its chain results."""
    seeds = chain_seeds(config.seed, config.chains)
    tasks = []
    for pi, p in enumerate(problems):
        for c in range(config.chains):
            tasks.append(((pi, c), p.seqs, p.d, p.config.to_dict(), seeds[c], p.S0_diag, p.frozen))
    total = len(tasks)
    done_count = [0]
    iters = config.iterations
    last_it = {}

    def emit(task_id, it, ll, k):
        last_it[task_id] = it
        if progress is None:
            return
        pi, c = task_id
        frac = sum(last_it.values()) / float(total * iters)
        progress(SegmentationProgress(chain=pi * config.chains + c, iteration=int(it), total_iterations=iters,
                                      log_likelihood=float(ll), num_modes=int(k), arm=problems[pi].arm,
                                      chains_done=done_count[0], total_chains=total, fraction=min(1.0, frac)))

    results: dict = {}
    jobs = config.jobs if config.jobs > 0 else _default_jobs(total)
    if config.executor == "dask":   # a Dask cluster (executors.py): the same tasks, the same seeds, the same result
        from lfd_segmentation.executors import run_tasks_dask
        results = run_tasks_dask(tasks, config.cluster, jobs, emit, done_count, cancel)
    elif jobs <= 1 or total == 1:
        for t in tasks:
            task_id = t[0]
            cfg = SegmentationConfig.from_dict(t[3])
            res = run_chain(t[1], t[2], cfg, t[4], t[5], t[6],
                            report=lambda it, ll, k, tid=task_id: emit(tid, it, ll, k),
                            should_stop=(cancel.is_set if cancel is not None else None))
            results[task_id] = res
            done_count[0] += 1
    else:
        results = _run_pool(tasks, jobs, emit, done_count, cancel)
    return [[results[(pi, c)] for c in range(config.chains)] for pi in range(len(problems))]


def _run_pool(tasks, jobs, emit, done_count, cancel):
    from lfd_segmentation.executors import spawn_environment

    ctx = mp.get_context("spawn")
    # one thread each, SIGINT ignored while they start (Ctrl-C is the parent's business, see
    # _init_worker), the caller's __main__ hidden (callers need no `if __name__ == "__main__"` guard)
    with spawn_environment():
        q = ctx.Queue()
        pool = ctx.Pool(jobs, initializer=_init_worker, initargs=(q,))
    results = {}
    try:
        pending = [pool.apply_async(_worker, (t,)) for t in tasks]
        while pending:
            if cancel is not None and cancel.is_set():
                raise SegmentationCancelled("segmentation cancelled")
            # forward progress for at most 50 ms, then look at cancel and results again
            deadline = time.monotonic() + 0.05
            while True:
                try:
                    item = q.get(timeout=max(0.0, deadline - time.monotonic()))
                except queue_mod.Empty:
                    break
                emit(*item)
                if time.monotonic() >= deadline:
                    break
            still = []
            for a in pending:
                if a.ready():
                    tid, res = a.get()   # re-raises a worker's exception here
                    results[tid] = res
                    done_count[0] += 1
                else:
                    still.append(a)
            pending = still
        try:
            while True:
                emit(*q.get_nowait())
        except queue_mod.Empty:
            pass
        pool.close()
        pool.join()
        q.close()
    except BaseException:
        # stop the workers in the background so that a cancel returns at once
        def _stop():
            pool.terminate()
            pool.join()
            q.close()
        threading.Thread(target=_stop, name="lfd-segmentation-pool-stop", daemon=True).start()
        raise
    return results


# ---------------------------------------------------------------------------------------------
# from chain results to labels and a model
# ---------------------------------------------------------------------------------------------

def _raw_parameters(A: np.ndarray, Sigma: np.ndarray, pp: Preprocessing, r: int, affine: bool) -> dict:
    """Map a mode's VAR parameters from preprocessed to raw units (y_raw = s * y + mu)."""
    s, mu = pp.scale[pp.keep], pp.mean[pp.keep]
    d = len(s)
    blocks = [np.diag(s) @ A[:, j * d:(j + 1) * d] @ np.diag(1.0 / s) for j in range(r)]
    b = mu - sum(B @ mu for B in blocks)
    if affine:
        b = b + s * A[:, r * d]
    return {"A_raw": [B.tolist() for B in blocks], "b_raw": b.tolist(), "Sigma_raw": (np.diag(s) @ Sigma @ np.diag(s)).tolist()}


def _prior_record(problem: Problem, hyper: dict) -> dict:
    """The MNIW prior of the kept chain at its last sweep (as built by :func:`sampler.make_prior`, with
    the scales the chain resampled, when it did)."""
    cfg = problem.config.replace(sigma_scale=hyper.get("sigma_scale"), k_precision=hyper.get("k_precision"),
                                 nu_offset=hyper.get("nu_offset"))
    m = problem.d * cfg.ar_order + int(cfg.affine)
    p = make_prior(problem.d, m, cfg, problem.S0_diag)
    return {"M": "identity" if cfg.prior_mean == "identity" else "zeros", "K": f"{cfg.k_precision} * I",
            "nu": float(p.nu), "S0_diag": np.diag(p.S0).tolist(),
            "mean_Sigma_diag": (cfg.sigma_scale * problem.S0_diag).tolist(),
            "sigma_scale": cfg.sigma_scale, "k_precision": cfg.k_precision,
            "resampled": {"sigma_scale": problem.config.resample_sigma_scale,
                          "k_precision": problem.config.resample_k_precision, "nu": problem.config.resample_nu}}


def finish(problem: Problem, results: list[ChainResult], next_label: int) -> tuple[FitResult, int]:
    """Keep the best chain, relabel its modes (library modes keep their ids, new ones get
    ``next_label, next_label + 1, ...`` in order of first appearance). Returns the result and the
    next free label."""
    lls = [r.log_likelihood for r in results]
    best = int(np.argmax(lls))
    br = results[best]
    cfg = problem.config
    mapping: dict[int, int] = {}
    for z in br.z:
        for k in z:
            k = int(k)
            if k in mapping:
                continue
            if k in br.frozen_id:
                mapping[k] = br.frozen_id[k]
            else:
                mapping[k] = next_label
                next_label += 1
    labels = [[np.full(L, -1, np.int64) for L in lens] for lens in problem.chunk_lengths]
    for si, seq in enumerate(problem.seqs):
        zz = np.array([mapping[int(k)] for k in br.z[si]], np.int64)
        labels[problem.seq_index[si]] = labels_for_chunks(seq, zz)
    usage: dict[int, int] = {}
    for si, z in enumerate(br.z):
        for lab in {mapping[int(k)] for k in z}:
            usage[lab] = usage.get(lab, 0) + 1
    if problem.frozen is not None:   # a library mode's count includes the library's own sequences
        for lab, c in zip(problem.frozen.ids, problem.frozen.counts):
            if lab in usage:
                usage[lab] += int(c)
    modes = []
    for k, lab in sorted(mapping.items(), key=lambda kv: kv[1]):
        A = np.asarray(br.A[k])
        S = np.asarray(br.Sigma[k])
        mode = {"label": int(lab), "A": A.tolist(), "Sigma": S.tolist(), "num_sequences": usage.get(lab, 0),
                "num_steps": int(sum(np.sum(z == k) for z in br.z)), "from_library": k in br.frozen_id}
        mode.update(_raw_parameters(A, S, problem.preprocessing, cfg.ar_order, cfg.affine))
        modes.append(mode)
    chains = [ChainSummary(c, r.seed, r.iterations, r.log_likelihood, len({int(k) for z in r.z for k in np.unique(z)}),
                           list(r.trace)) for c, r in enumerate(results)]
    model = {
        "format": MODEL_FORMAT, "version": MODEL_VERSION,
        "arm": ARM_NAMES[problem.arm],
        "dimension": problem.d, "ar_order": cfg.ar_order, "affine": cfg.affine,
        "modelled_dimensions": [int(i) for i in np.flatnonzero(problem.preprocessing.keep)],
        "preprocessing": {**problem.preprocessing.to_dict(), "smoothing_radius": cfg.smoothing_radius},
        "prior": _prior_record(problem, br.hyper),
        "hyperparameters": br.hyper,
        "best_chain": best, "chain_seed": br.seed, "chain_seeds": [r.seed for r in results],
        "acceptance": br.accept,
        "num_objects": len(problem.seqs) + (problem.frozen.n_objects if problem.frozen is not None else 0),
        "modes": modes,
    }
    num = len(mapping)
    return FitResult(labels, num, float(br.log_likelihood), best, chains, model, results), next_label


# ---------------------------------------------------------------------------------------------
# public API
# ---------------------------------------------------------------------------------------------

def fit(sequences: Sequence, config: SegmentationConfig = SegmentationConfig(), names: Sequence[str] | None = None,
        library=None, arm: int = ARM_LEFT, progress: Callable | None = None,
        cancel: threading.Event | None = None) -> FitResult:
    """Segment plain arrays: each item a (T, D) array, or a list of (T_c, D) chunks (forced breaks).

    ``library`` (a :class:`~lfd_segmentation.library.SkillLibrary`) supplies frozen modes for
    ``arm`` and its preprocessing; labels of recognised modes are the library's ids.
    """
    seqs = [[s] if isinstance(s, np.ndarray) and s.ndim == 2 else list(s) for s in sequences]
    names = list(names) if names is not None else [f"sequence {i}" for i in range(len(seqs))]
    cfg, frozen, pp, next_label = _library_setup(config, library, arm)
    problem = prepare(seqs, names, cfg, frozen, pp, arm)
    results = run_problems([problem], cfg, progress, cancel)
    return finish(problem, results[0], next_label)[0]


def _library_setup(config: SegmentationConfig, library, arm: int):
    if library is None:
        return config, None, None, 0
    entry = library.arm_entry(arm)
    next_label = library.next_label()
    if entry is None:
        return config, None, None, next_label
    cfg = config.replace(ar_order=entry.ar_order, affine=entry.affine)
    return cfg, entry.frozen(), entry.preprocessing, next_label


def arm_chunks(demo: Demonstration, arm: int) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """The 8-D state (position, sign-continuous quaternion, gripper) of ``arm`` over each of its active runs."""
    state = demo.arm_state(arm).copy()
    state[:, 3:7] = quat_make_continuous(state[:, 3:7])
    runs = demo.active_runs(arm)
    return [state[s:e + 1] for s, e in runs], [np.arange(s, e + 1) for s, e in runs]


def segment_demonstrations(demos: list[Demonstration], config: SegmentationConfig = SegmentationConfig(),
                           library=None, progress: Callable | None = None,
                           cancel: threading.Event | None = None) -> Segmentation:
    """Segment whole demonstrations per arm (Ch. 5.3.1) with the BP-AR-HMM (Ch. 4.4.2).

    Each arm is its own model (its own library of motion categories) over the steps where it is
    active; the sequence of a demonstration restarts at every active-arm switch (forced break).
    Steps where the arm is inactive get label -1. Labels are unique across arms: the right arm's
    new modes are numbered after the left arm's.
    """
    if not demos:
        raise DataError("no demonstrations given")
    ids = [d.demo_id for d in demos]
    dup = sorted({i for i in ids if ids.count(i) > 1})
    if dup:
        raise DataError(f"duplicate demonstration ids: {dup}")
    for d in demos:
        d.validate(min_steps=SEGMENTATION_MIN_STEPS)
    config.check()
    problems, per_arm = [], []
    next_label = library.next_label() if library is not None else 0
    for arm in (ARM_LEFT, ARM_RIGHT):
        members = [(d, *arm_chunks(d, arm)) for d in demos]
        members = [m for m in members if m[1]]
        # an arm that is never active for more than r steps in a row (a glitch) is not modelled
        if not any(len(c) > config.ar_order for m in members for c in m[1]):
            continue
        cfg, frozen, pp, _ = _library_setup(config, library, arm)
        names = [f"demonstration {m[0].demo_id!r} ({ARM_NAMES[arm]} arm)" for m in members]
        problems.append(prepare([m[1] for m in members], names, cfg, frozen, pp, arm, min_steps=1))
        per_arm.append((arm, members))
    t0 = time.time()
    results = run_problems(problems, config, progress, cancel)
    out_demos, chains, models = [], [], []
    total_ll, num_modes, best_chain = 0.0, 0, 0
    for (arm, members), problem, res in zip(per_arm, problems, results):
        first_new = next_label
        fr, next_label = finish(problem, res, next_label)
        fr.model["label_offset"] = first_new            # this arm's new categories are first_new, first_new + 1, ...
        fr.model["labels"] = [m["label"] for m in fr.model["modes"]]
        for (demo, _, idx), lab_chunks in zip(members, fr.labels):
            labels = np.full(demo.num_steps, -1, np.int64)
            for ix, lab in zip(idx, lab_chunks):
                labels[ix] = lab
            breaks = [s.step_index for s in demo.arm_switches]
            out_demos.append(DemoLabels(demo.demo_id, arm, labels,
                                        segments_from_labels(labels, demo.demo_id, arm, breaks)))
        base = len(chains)
        for c in fr.chains:
            chains.append(ChainSummary(base + c.chain, c.seed, c.iterations, c.log_likelihood, c.num_motion_categories,
                                       c.log_likelihood_trace))
        if not models:
            best_chain = base + fr.best_chain
        fr.model["chain_index_offset"] = base
        models.append(fr.model)
        total_ll += fr.log_likelihood
        num_modes += fr.num_modes
    model = {"format": "lfd.segmentation_model", "version": 1, "seed": int(config.seed),
             "config": config.to_dict(), "arms": models, "wall_time_s": time.time() - t0,
             "labels_used": sorted({int(x) for d in out_demos for x in d.labels if x >= 0})}
    return Segmentation(out_demos, num_modes, total_ll, int(config.seed), best_chain, chains, model)


__all__ = ["SegmentationProgress", "SegmentationCancelled", "FitResult", "fit", "segment_demonstrations",
           "prepare", "run_problems", "finish", "chain_seeds", "arm_chunks"]
