"""Clustering-only diagnosis of the E-M option sets on Light-Chain subgoals (thesis Sec. 3.4.1; issue #16).

No agents are trained: the subgoal samples of each repeat are collected exactly as ``lfd subgoals``
collects them (same seed sequence (seed, repeat), so the same samples as the agent run), then E-M
is fitted for every K with each variant below, and every fit's termination sets (Mahalanobis
balls, radius = largest distance of the cluster's own points) are scored against the true light
of each sample:

- ``coverage``: mean over clusters of the fraction of *all* samples inside the cluster's set
  (a light's perfect set holds about 1/3; a set holding 0.9 terminates almost everywhere);
- ``max_cov``: the largest coverage of any cluster;
- ``purity``: fraction of samples whose cluster's majority light is their own light (hard labels);
- ``set_purity``: mean over clusters of the fraction of the samples inside its set that are of
  its majority light (1.0: the set is one light's);
- ``lights``: how many of the three lights are the majority light of some cluster with
  set_purity >= 0.75 (the separable options an agent gets; the hand-coded sets, printed as
  K = 0, score about 0.8-0.85: beacons of different colours can lie close together);
- ``ll``: log likelihood of the kept fit (of 10 restarts).

Usage: nice -n 10 tools/with-overlay python benchmarks/subgoals_em_clusters.py --repeats 5 --seed 0 --cache /tmp/s6_16
"""
from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np

from lfd_segmentation.subgoals.em import fit_em
from lfd_segmentation.subgoals.experiment import DEFAULT_SCALE, collect_subgoals
from lfd_segmentation.subgoals.options import termination_sets_from_clusters


def repeat_data(cfg, r: int, cache: str | None, return_rng: bool = False):
    """The samples and E-M seeds of repeat r, as experiment.run_repeat draws them (and the
    stream, where run_repeat goes on to draw the gestation and novel tasks)."""
    path = os.path.join(cache, f"samples_seed{cfg.seed}_r{r}.npz") if cache else None
    rng = np.random.default_rng(np.random.SeedSequence([int(cfg.seed), int(r)]))
    if path and os.path.exists(path):
        with np.load(path) as f:
            samples = f["samples"]
            rng.bit_generator.state = json.loads(str(f["state"]))   # where collection left the stream
    else:
        samples, _ = collect_subgoals(cfg, rng)
        if path:
            os.makedirs(cache, exist_ok=True)
            np.savez(path, samples=samples, state=json.dumps(rng.bit_generator.state))
    _igmm_seed = int(rng.integers(2 ** 31))
    em_seeds = {int(k): int(rng.integers(2 ** 31)) for k in cfg.em_k}
    return (samples, em_seeds, rng) if return_rng else (samples, em_seeds)


def score(X, z, labels, sets) -> dict:
    K = sets.count
    inside = sets.contains(X)
    cov = inside.mean(axis=0)
    maj = np.array([np.bincount(z[labels == k], minlength=3).argmax() if np.any(labels == k) else -1
                    for k in range(K)])
    purity = float(np.mean(maj[labels] == z))
    sp = np.array([float(np.mean(z[inside[:, k]] == maj[k])) if inside[:, k].any() else 0.0 for k in range(K)])
    lights = len({int(maj[k]) for k in range(K) if sp[k] >= 0.75})
    return {"coverage": float(cov.mean()), "max_cov": float(cov.max()), "purity": purity,
            "set_purity": float(sp.mean()), "lights": lights}


def fit_from_lights(X, z, k: int):
    """Reference: one E-M run started from the true lights (for K > 3 the lights split in turn along
    their broadest dimension, K < 3 merges the last lights): is a light-structured optimum more
    likely than what the restarts keep?"""
    from sklearn.mixture import GaussianMixture

    lab = np.minimum(z, k - 1) if k < 3 else z.copy()
    nxt = 3
    while nxt < k:
        sizes = np.bincount(lab)
        c = int(sizes.argmax())
        m = lab == c
        dim = int(X[m].var(axis=0).argmax())
        lab[m & (X[:, dim] > np.median(X[m, dim]))] = nxt
        nxt += 1
    means = np.array([X[lab == j].mean(0) for j in range(k)])
    precs = np.array([np.linalg.inv(np.cov(X[lab == j].T) + 1e-6 * np.eye(6)) for j in range(k)])
    w = np.bincount(lab, minlength=k) / len(lab)
    gm = GaussianMixture(k, covariance_type="full", n_init=1, max_iter=200, tol=1e-3, reg_covar=1e-6,
                         weights_init=w, means_init=means, precisions_init=precs, random_state=0).fit(X)

    class R:
        pass
    r = R()
    r.labels, r.means, r.covariances = gm.predict(X), gm.means_, gm.covariances_
    r.log_likelihood = float(gm.score(X) * len(X))
    return r


VARIANTS = {
    # name: fit_em keyword arguments
    "kmeans (before)": dict(init="kmeans"),
    "random_from_data": dict(init="random_from_data"),
    "random resp.": dict(init="random"),
    "k-means++": dict(init="k-means++"),
    "from lights": None,
}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--cache", default=None)
    p.add_argument("--variants", nargs="+", default=list(VARIANTS))
    p.add_argument("--k", type=int, nargs="+", default=[2, 3, 4, 5, 6])
    p.add_argument("--json", default=None)
    a = p.parse_args()
    cfg = DEFAULT_SCALE.__class__(**{**DEFAULT_SCALE.__dict__, "seed": a.seed})
    rows = []
    for r in range(a.repeats):
        t0 = time.time()
        samples, em_seeds = repeat_data(cfg, r, a.cache)
        X, z = samples[:, :6], samples[:, 6].astype(int)
        print(f"# repeat {r}: {len(X)} samples (collected/loaded in {time.time() - t0:.0f} s)", flush=True)
        from lfd_segmentation.subgoals.options import hand_coded_light_chain
        hc = hand_coded_light_chain()
        s = score(X, z, z, hc)
        print(f"r{r} hand-coded K=0 cov={s['coverage']:.2f} max_cov={s['max_cov']:.2f} set_purity={s['set_purity']:.2f} "
              f"lights={s['lights']}", flush=True)
        for v in a.variants:
            for k in a.k:
                t0 = time.time()
                em = (fit_from_lights(X, z, k) if v == "from lights" else
                      fit_em(X, k, 10, seed=em_seeds.get(k, k), **VARIANTS[v]))
                sets = termination_sets_from_clusters(X, em.labels, em.means, em.covariances)
                s = score(X, z, em.labels, sets)
                s.update(repeat=r, variant=v, k=k, ll=em.log_likelihood, secs=time.time() - t0)
                rows.append(s)
                print(f"r{r} {v:18s} K={k} ll={s['ll']:10.1f} cov={s['coverage']:.2f} max_cov={s['max_cov']:.2f} "
                      f"purity={s['purity']:.2f} set_purity={s['set_purity']:.2f} lights={s['lights']} "
                      f"({s['secs']:.1f} s)", flush=True)
    print("\n| variant | K | coverage (mean) | max coverage (mean) | purity | set purity | lights (per repeat) | ll (mean) |")
    print("|---|---|---|---|---|---|---|---|")
    for v in a.variants:
        for k in a.k:
            rr = [x for x in rows if x["variant"] == v and x["k"] == k]
            print(f"| {v} | {k} | {np.mean([x['coverage'] for x in rr]):.2f} | {np.mean([x['max_cov'] for x in rr]):.2f} | "
                  f"{np.mean([x['purity'] for x in rr]):.2f} | {np.mean([x['set_purity'] for x in rr]):.2f} | "
                  f"{' '.join(str(x['lights']) for x in rr)} | {np.mean([x['ll'] for x in rr]):.0f} |")
    if a.json:
        with open(a.json, "w") as f:
            json.dump(rows, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
