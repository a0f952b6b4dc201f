"""The Light-Chain experiment of thesis Sec. 3.5-3.6 (Figures 3.2 and 3.3), Algorithm 3 end to end.

Per repeat:

1. subgoal discovery: the no-options agent solves tasks from the distribution (a fresh task every
   ``collect_episodes_per_task`` episodes, its top level reset) and records the agent-space state
   whenever the salience function fires, until ``subgoal_samples`` (10,000) are collected. The
   thesis does not say how many episodes a task is kept for; the default is 1, so that the
   subgoals are independent draws over the task distribution, as the IGMM (an exchangeable model)
   assumes. With 10 episodes per task, every task gives about 10 samples per light with the same
   offsets to the other two lights, and the IGMM gives the tight groups of a few tasks (most often
   tasks whose three lights are all close) clusters of their own: with seed 0, repeats 4 and 5
   had 4 and 6 clusters; with 1 episode per task both have 3;
2. clustering: IGMM (burn-in, then keep the best-joint-likelihood sample) and E-M for every K in
   ``em_k`` (10 restarts each, from random data points: em.py);
3. termination sets from the clusters (Mahalanobis balls), plus the hand-coded perfect sets; the
   IGMM's degenerate and redundant clusters are not made options (``options.option_sets_from_clusters``,
   a stated deviation; ``igmm_option_rule=False`` maps every cluster, as the thesis does). E-M is
   told K, so its K clusters all become options (Figure 3.3b measures K options); what the rule
   would drop there is reported;
4. for every option set: a gestation period (``gestation_episodes`` episodes, each on a new task
   with the top level reset, options learning off-policy and not invocable), then the option
   policies are frozen;
5. evaluation: ``novel_tasks`` new tasks (the same ones for every agent of the repeat), ``episodes``
   episodes each with the top level reset per task; steps per episode recorded for the agent
   without options and for every option agent.

Measures: the cumulative steps over the episodes of a task (Figure 3.3), mean over tasks and
repeats with a 95 % confidence interval (normal approximation over all task runs).
"""
from __future__ import annotations

import dataclasses
import json
import os
import time
from dataclasses import dataclass, field

import numpy as np

from lfd_segmentation.subgoals import agents, lightchain
from lfd_segmentation.subgoals.em import EM_INITS, fit_em
from lfd_segmentation.subgoals.igmm import fit_igmm
from lfd_segmentation.subgoals.options import (TerminationSets, hand_coded_light_chain, option_sets_from_clusters,
                                               termination_sets_from_clusters)


@dataclass
class ExperimentConfig:
    """Defaults: the thesis' scale (Sec. 3.4.1, 3.5.2) except ``gestation_episodes`` (see README)."""
    subgoal_samples: int = 10000
    collect_episodes_per_task: int = 1   # a fresh task every episode (independent subgoals; module docstring)
    igmm_burn_in: int = 10000
    igmm_samples: int = 10000
    igmm_prior_scale: float = 1.0
    igmm_chains: int = 1             # independent chains; the highest-joint sample over all of them is kept
    igmm_option_rule: bool = True    # degenerate / redundant IGMM clusters are not made options (options.py)
    em_restarts: int = 10
    em_init: str = "random_from_data"   # restarts from K random data points (em.py); "kmeans": the old starts
    em_k: tuple = (2, 3, 4, 5, 6)
    gestation_episodes: int = 400
    novel_tasks: int = 1000
    episodes: int = 10
    repeats: int = 10
    max_steps: int = agents.MAX_EPISODE_STEPS
    max_option_steps: int = agents.MAX_OPTION_STEPS
    option_check_trials: int = 300
    seed: int = 0

    def validate(self) -> None:
        for name in ("subgoal_samples", "collect_episodes_per_task", "igmm_samples", "igmm_chains", "em_restarts",
                     "novel_tasks", "episodes", "repeats", "max_steps", "max_option_steps"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        for name in ("igmm_burn_in", "gestation_episodes", "option_check_trials"):
            if int(getattr(self, name)) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        if not self.em_k or any(int(k) < 1 for k in self.em_k):
            raise ValueError(f"em_k must list cluster counts >= 1, got {self.em_k}")
        if 3 not in tuple(self.em_k):
            raise ValueError("em_k must include 3 (the E-M (K = 3) agent of Figure 3.3a)")
        if self.em_init not in EM_INITS:
            raise ValueError(f"em_init must be one of {EM_INITS}, got {self.em_init!r}")
        if not self.igmm_prior_scale > 0:
            raise ValueError(f"igmm_prior_scale must be positive, got {self.igmm_prior_scale}")


THESIS_SCALE = ExperimentConfig()
# The default scale: 100 novel tasks (thesis 1,000), 5 repeats (10), IGMM 4 chains x (250 + 250)
# sweeps (one chain of 10,000 + 10,000), the highest-joint sample of the four kept: a single chain
# can keep a light's cluster split for thousands of sweeps. Measured with seed 0: 1271 s wall at
# load 2-7 on 2 shared cores (--jobs 1, before E-M ran single-threaded); per repeat, measured part
# by part: about 30 CPU-s IGMM, 8 E-M (5 fits single-threaded; 50 with 2 BLAS threads spinning),
# 40 gestation (7 option sets), 10 evaluation, 22 subgoal collection (one episode per task); so an
# estimated 10 min unloaded, 5-6 with --jobs 2. Thesis scale: per repeat IGMM 20,000 sweeps
# (260-340 CPU-s), evaluation 90, the rest as here: 420-500 CPU-s, 70-83 min for 10 repeats with
# --jobs 1, about 40 with --jobs 2 on 2 free cores.
DEFAULT_SCALE = dataclasses.replace(THESIS_SCALE, novel_tasks=100, repeats=5, igmm_chains=4, igmm_burn_in=250,
                                    igmm_samples=250)


@dataclass
class RepeatResult:
    samples: np.ndarray                 # (N, 7): agent-space subgoals and the true light colour
    igmm_labels: np.ndarray
    igmm_clusters: int
    igmm_alpha: float
    igmm_chain_log_joints: tuple
    igmm_options: object                # options.OptionSelection of the IGMM clusters
    em_rule: dict                       # K -> (degenerate, redundant) clusters the rule would drop (not applied)
    em_log_likelihood: dict
    sets: dict                          # agent name -> TerminationSets
    steps: dict                         # agent name -> (tasks, episodes)
    option_success: dict                # agent name -> per option fraction
    collect_episodes: int
    seconds: dict = field(default_factory=dict)


def agent_names(cfg: ExperimentConfig) -> list[str]:
    return ["none", "hand-coded", "IGMM"] + [f"E-M ({k})" for k in cfg.em_k]


def _progress_total(cfg: ExperimentConfig) -> int:
    n_opt = 2 + len(cfg.em_k)
    return cfg.repeats * (2 + n_opt + (n_opt + 1) * cfg.novel_tasks)


def collect_subgoals(cfg: ExperimentConfig, rng: np.random.Generator):
    """Step 1 of Algorithm 3 with the salience function of Sec. 3.5.1. Returns ((N, 7) samples, episodes run)."""
    out = np.zeros((cfg.subgoal_samples, 7))
    n = 0
    episodes = 0
    while n < cfg.subgoal_samples:
        task = lightchain.random_task(rng)
        w = agents.new_top_weights(0)
        _, n = agents.run(task, cfg.collect_episodes_per_task, int(rng.integers(2 ** 31)), agents.NO_OPTIONS, w,
                          salient_out=out, n_salient=n, max_steps=cfg.max_steps)
        episodes += cfg.collect_episodes_per_task
    return out, episodes


def train_options(sets: TerminationSets, cfg: ExperimentConfig, gestation_tasks, seeds) -> np.ndarray:
    """Gestation: the option agent acts with primitive actions only, every option learns off-policy."""
    w_opt = agents.new_option_weights(sets.count)
    for task, s in zip(gestation_tasks, seeds):
        w_top = agents.new_top_weights(sets.count)
        agents.run(task, 1, int(s), agents.WITH_OPTIONS, w_top, w_opt, sets, invoke_options=False, learn_options=True,
                   max_steps=cfg.max_steps, max_option_steps=cfg.max_option_steps)
    return w_opt


def evaluate(cfg: ExperimentConfig, tasks, seeds, sets: TerminationSets | None, w_opt, tick=None) -> np.ndarray:
    steps = np.zeros((len(tasks), cfg.episodes), np.int64)
    for i, (task, s) in enumerate(zip(tasks, seeds)):
        if sets is None:
            w_top = agents.new_top_weights(0)
            steps[i], _ = agents.run(task, cfg.episodes, int(s), agents.NO_OPTIONS, w_top, max_steps=cfg.max_steps)
        else:
            w_top = agents.new_top_weights(sets.count)
            steps[i], _ = agents.run(task, cfg.episodes, int(s), agents.WITH_OPTIONS, w_top, w_opt, sets,
                                     invoke_options=True, max_steps=cfg.max_steps,
                                     max_option_steps=cfg.max_option_steps)
        if tick:
            tick()
    return steps


def run_repeat(cfg: ExperimentConfig, r: int, progress=None) -> RepeatResult:
    rng = np.random.default_rng(np.random.SeedSequence([int(cfg.seed), int(r)]))
    secs = {}
    stage = {"text": ""}

    def tick(text=None):
        if text is not None:
            stage["text"] = text
        if progress:
            progress(r, stage["text"])

    t0 = time.time()
    stage["text"] = "collecting subgoals"
    samples, n_episodes = collect_subgoals(cfg, rng)
    X = samples[:, :6]
    secs["collect"] = time.time() - t0
    tick()
    t0 = time.time()
    stage["text"] = "clustering (IGMM, E-M)"
    ig = fit_igmm(X, cfg.igmm_burn_in, cfg.igmm_samples, seed=int(rng.integers(2 ** 31)),
                  prior_scale=cfg.igmm_prior_scale, chains=cfg.igmm_chains)
    sel = option_sets_from_clusters(X, ig.labels, ig.means, ig.covariances, "IGMM")
    sets = {"hand-coded": hand_coded_light_chain(),
            "IGMM": sel.sets if cfg.igmm_option_rule else
            termination_sets_from_clusters(X, ig.labels, ig.means, ig.covariances, "IGMM")}
    secs["igmm"] = time.time() - t0
    em_ll = {}
    em_rule = {}
    for k in cfg.em_k:
        em = fit_em(X, int(k), cfg.em_restarts, seed=int(rng.integers(2 ** 31)), init=cfg.em_init)
        sets[f"E-M ({k})"] = termination_sets_from_clusters(X, em.labels, em.means, em.covariances, f"E-M ({k})")
        em_ll[int(k)] = em.log_likelihood
        es = option_sets_from_clusters(X, em.labels, em.means, em.covariances)
        em_rule[int(k)] = (es.degenerate, es.redundant)
    secs["em"] = time.time() - t0 - secs["igmm"]
    tick()
    gest_tasks = [lightchain.random_task(rng) for _ in range(cfg.gestation_episodes)]
    gest_seeds = rng.integers(2 ** 31, size=cfg.gestation_episodes)
    tasks = [lightchain.random_task(rng) for _ in range(cfg.novel_tasks)]
    seeds = rng.integers(2 ** 31, size=cfg.novel_tasks)
    check_seed = int(rng.integers(2 ** 31))
    steps = {}
    success = {}
    t0 = time.time()
    stage["text"] = "agent: none"
    steps["none"] = evaluate(cfg, tasks, seeds, None, None, tick)
    for name in agent_names(cfg)[1:]:
        s = sets[name]
        stage["text"] = f"gestation: {name}"
        w_opt = train_options(s, cfg, gest_tasks, gest_seeds)
        tick()
        success[name] = agents.option_success(w_opt, s, cfg.option_check_trials, check_seed,
                                              cfg.max_option_steps).tolist() if cfg.option_check_trials else []
        stage["text"] = f"agent: {name}"
        steps[name] = evaluate(cfg, tasks, seeds, s, w_opt, tick)
    secs["agents"] = time.time() - t0
    return RepeatResult(samples=samples, igmm_labels=ig.labels, igmm_clusters=ig.num_clusters, igmm_alpha=ig.alpha,
                        igmm_chain_log_joints=ig.chain_best_log_joints, igmm_options=sel, em_rule=em_rule,
                        em_log_likelihood=em_ll, sets=sets, steps=steps, option_success=success,
                        collect_episodes=n_episodes, seconds=secs)


def cumulative_summary(steps: np.ndarray):
    """steps: (runs, episodes) -> mean cumulative curve and 95 % CI half-width (normal approx.)."""
    c = np.cumsum(np.asarray(steps, float), axis=1)
    n = c.shape[0]
    mean = c.mean(axis=0)
    half = 1.96 * c.std(axis=0, ddof=1) / np.sqrt(n) if n > 1 else np.zeros_like(mean)
    return mean, half


def summarize(cfg: ExperimentConfig, results: list[RepeatResult]) -> dict:
    from lfd_segmentation.metrics import hamming_distance

    names = agent_names(cfg)
    agents_out = {}
    for name in names:
        allsteps = np.concatenate([res.steps[name] for res in results], axis=0)
        mean, half = cumulative_summary(allsteps)
        per_repeat = [float(np.cumsum(res.steps[name], axis=1)[:, -1].mean()) for res in results]
        agents_out[name] = {"cumulative_mean": mean.tolist(), "cumulative_ci95": half.tolist(),
                            "final_mean": float(mean[-1]), "final_ci95": float(half[-1]),
                            "final_mean_per_repeat": per_repeat,
                            "capped_episodes": int((allsteps >= cfg.max_steps).sum()),
                            "option_success": [res.option_success.get(name, []) for res in results]}
    clusters = [res.igmm_clusters for res in results]
    return {
        "config": {k: (list(v) if isinstance(v, tuple) else v) for k, v in dataclasses.asdict(cfg).items()},
        "agents": agents_out,
        "igmm_clusters_per_repeat": clusters,
        "igmm_found_3": int(sum(c == 3 for c in clusters)),
        "igmm_cluster_sizes_per_repeat": [list(res.igmm_options.sizes) for res in results],
        "igmm_options_per_repeat": [res.sets["IGMM"].count for res in results],
        "igmm_not_options_per_repeat": [{"degenerate": list(res.igmm_options.degenerate),
                                         "redundant": list(res.igmm_options.redundant)} if cfg.igmm_option_rule else
                                        {"degenerate": [], "redundant": []} for res in results],
        "em_rule_would_drop_per_repeat": [{str(k): {"degenerate": list(v[0]), "redundant": list(v[1])}
                                           for k, v in res.em_rule.items()} for res in results],
        "igmm_alpha_per_repeat": [res.igmm_alpha for res in results],
        "igmm_chain_best_log_joints_per_repeat": [list(res.igmm_chain_log_joints) for res in results],
        "igmm_hamming_vs_light_per_repeat": [hamming_distance(res.samples[:, 6].astype(int), res.igmm_labels)
                                             for res in results],
        "termination_radii": {name: [res.sets[name].radii.tolist() for res in results] for name in names[1:]},
        "em_log_likelihood_per_repeat": [{str(k): v for k, v in res.em_log_likelihood.items()} for res in results],
        "collect_episodes_per_repeat": [res.collect_episodes for res in results],
        "seconds_per_repeat": [res.seconds for res in results],
    }


def _atomic_write(path: str, data: bytes) -> None:
    from lfd_data.atomic import write_bytes

    write_bytes(path, data)   # the one home of atomic writes (temp file, fsync, rename)


def _save_fig(fig, path: str) -> None:
    import io
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    _atomic_write(path, buf.getvalue())


def plot_clusters(samples: np.ndarray, labels: np.ndarray, path: str, n_points: int = 1000, seed: int = 0,
                  title_suffix: str = "") -> None:
    """Figure 3.2: IGMM clusters projected onto (Green N/S, Green E/W) and (Green N/S, Blue N/S)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    rng = np.random.default_rng(seed)
    idx = rng.choice(samples.shape[0], size=min(n_points, samples.shape[0]), replace=False)
    markers = ["o", "^", "s", "x", "+", "D", "v", "*", "<", ">"]
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.6))
    pairs = [(1, 4, "(a) Green-N/S vs Green-E/W"), (1, 2, "(b) Green-N/S vs Blue-N/S")]
    for ax, (i, j, title) in zip(axes, pairs):
        for k in np.unique(labels[idx]):
            m = idx[labels[idx] == k]
            ax.scatter(samples[m, i], samples[m, j], s=10, marker=markers[int(k) % len(markers)],
                       label=f"cluster {int(k) + 1} ({int((labels == k).sum())} pts)", alpha=0.7)
        ax.set_xlabel(lightchain.AGENT_SPACE[i])
        ax.set_ylabel(lightchain.AGENT_SPACE[j])
        ax.set_title(title)
        ax.set_xlim(-10, 10)
        ax.set_ylim(-10, 10)
    axes[0].legend(fontsize=7, loc="upper right")
    fig.suptitle(f"IGMM clustering of agent-space subgoals{title_suffix}: {int(labels.max()) + 1} clusters "
                 f"({idx.size} of {samples.shape[0]} points shown)")
    _save_fig(fig, path)
    plt.close(fig)


def plot_performance(summary: dict, names: list[str], path: str, title: str) -> None:
    """Figure 3.3: cumulative steps to finish each episode, mean with 95 % CI band."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6.4, 4.6))
    for name in names:
        a = summary["agents"][name]
        m = np.array(a["cumulative_mean"])
        h = np.array(a["cumulative_ci95"])
        x = np.arange(1, m.size + 1)
        label = "no options" if name == "none" else name + (" options" if not name.startswith("E-M") else "")
        ax.plot(x, m, marker="o", ms=3, label=label)
        ax.fill_between(x, m - h, m + h, alpha=0.25)
    ax.set_xlabel("episode")
    ax.set_ylabel("cumulative steps")
    ax.set_title(title)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    _save_fig(fig, path)
    plt.close(fig)


def table_markdown(summary: dict, names: list[str]) -> str:
    cfg = summary["config"]
    lines = [f"| agent | cumulative steps after {cfg['episodes']} episodes (mean ± 95 % CI) | per repeat | "
             f"option success (greedy policy reaches its set in {cfg['max_option_steps']} steps) |",
             "|---|---|---|---|"]
    for name in names:
        a = summary["agents"][name]
        per = ", ".join(f"{v:.0f}" for v in a["final_mean_per_repeat"])
        succ = "; ".join("/".join(f"{x:.2f}" for x in s) for s in a["option_success"] if s) or "—"
        lines.append(f"| {'no options' if name == 'none' else name} | {a['final_mean']:.0f} ± {a['final_ci95']:.0f} "
                     f"| {per} | {succ} |")
    cl = summary["igmm_clusters_per_repeat"]
    lines.append("")
    op = summary["igmm_options_per_repeat"]
    sizes = "; ".join("/".join(str(n) for n in sz) for sz in summary["igmm_cluster_sizes_per_repeat"])
    lines.append(f"IGMM clusters per repeat: {cl} (3 clusters in {summary['igmm_found_3']} of {len(cl)} repeats; "
                 f"sizes {sizes}); options made: {op} (3 in {sum(o == 3 for o in op)} of {len(op)}; "
                 f"degenerate clusters, fewer than d + 1 samples, and redundant ones, all samples inside other "
                 f"options' sets, are not options{'' if summary['config']['igmm_option_rule'] else ': rule off'}); "
                 f"Hamming distance to the true light colour after matching: "
                 + ", ".join(f"{h:.3f}" for h in summary["igmm_hamming_vs_light_per_repeat"]))
    return "\n".join(lines) + "\n"


def write_outputs(cfg: ExperimentConfig, results: list[RepeatResult], out_dir: str) -> dict:
    os.makedirs(out_dir, exist_ok=True)
    summary = summarize(cfg, results)
    names = agent_names(cfg)
    plot_clusters(results[0].samples, results[0].igmm_labels, os.path.join(out_dir, "fig3_2_igmm_clusters.png"),
                  seed=cfg.seed, title_suffix=" (repeat 1)")
    plot_performance(summary, ["none", "IGMM", "E-M (3)", "hand-coded"], os.path.join(out_dir, "fig3_3a_agents.png"),
                     "(a) Comparative performance of agents")
    plot_performance(summary, ["none"] + [f"E-M ({k})" for k in cfg.em_k], os.path.join(out_dir, "fig3_3b_em_k.png"),
                     "(b) E-M with varying numbers of clusters")
    table = table_markdown(summary, names)
    _atomic_write(os.path.join(out_dir, "table.md"), table.encode())
    _atomic_write(os.path.join(out_dir, "results.json"), json.dumps(summary, indent=1).encode())
    buf = {f"steps_{n}": np.stack([res.steps[n] for res in results]) for n in names}
    import io
    b = io.BytesIO()
    np.savez_compressed(b, samples=np.stack([res.samples for res in results]),
                        igmm_labels=np.stack([res.igmm_labels for res in results]), **{
                            k.replace(" ", "_").replace("(", "").replace(")", ""): v for k, v in buf.items()})
    _atomic_write(os.path.join(out_dir, "steps.npz"), b.getvalue())
    summary["table"] = table
    return summary


_WORKER_QUEUE = None


def _worker_init(queue) -> None:
    global _WORKER_QUEUE
    _WORKER_QUEUE = queue


def _worker_repeat(cfg: ExperimentConfig, r: int) -> RepeatResult:
    q = _WORKER_QUEUE
    return run_repeat(cfg, r, None if q is None else (lambda rr, text: q.put((rr, text))))


def run_repeats_parallel(cfg: ExperimentConfig, jobs: int, progress=None) -> list[RepeatResult]:
    """The repeats in ``jobs`` worker processes, forked from a fresh fork server that has imported
    this module (so no thread pool of the calling process is forked, and the imports are done once).
    Every repeat draws from its own seed sequence (seed, repeat) and every compiled routine is
    seeded per call, so the results are those of one process, whatever ``jobs``."""
    import multiprocessing as mp
    import queue as queue_mod
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    ctx = mp.get_context("forkserver")
    ctx.set_forkserver_preload([__name__, "sklearn.mixture", "lfd_segmentation.metrics"])
    q = ctx.Queue() if progress else None
    expected = _progress_total(cfg)
    seen = 0

    def drain(block: bool) -> int:
        got = 0
        while True:
            try:
                r, text = q.get(timeout=5.0) if block else q.get_nowait()
            except queue_mod.Empty:
                return got
            progress(r, text)
            got += 1
            if block and seen + got >= expected:
                return got

    with ProcessPoolExecutor(max_workers=min(jobs, cfg.repeats), mp_context=ctx, initializer=_worker_init,
                             initargs=(q,)) as ex:
        futures = [ex.submit(_worker_repeat, cfg, r) for r in range(cfg.repeats)]
        pending = set(futures)
        while pending:
            _, pending = wait(pending, timeout=0.5, return_when=FIRST_COMPLETED)
            if q is not None:
                seen += drain(False)
        results = [f.result() for f in futures]
    if q is not None and seen < expected:
        seen += drain(True)
    return results


def run_experiment(cfg: ExperimentConfig, out_dir: str | None = None, progress=None, jobs: int = 1) -> dict:
    """Run every repeat (in ``jobs`` worker processes when > 1; the same results as one process)
    and (if out_dir) write figures, table, results.json and steps.npz."""
    cfg.validate()
    if int(jobs) < 1:
        raise ValueError(f"jobs must be >= 1, got {jobs}")
    if int(jobs) > 1 and cfg.repeats > 1:
        results = run_repeats_parallel(cfg, int(jobs), progress)
    else:
        results = [run_repeat(cfg, r, progress) for r in range(cfg.repeats)]
    if out_dir:
        return write_outputs(cfg, results, out_dir)
    s = summarize(cfg, results)
    s["table"] = table_markdown(s, agent_names(cfg))
    return s
