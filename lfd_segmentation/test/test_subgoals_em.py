"""E-M given K (em.fit_em, thesis Sec. 3.4.1): the 10 restarts start from random data points, the
kept fit reaches the lights' optimum for K >= 3, and the choice of starts changes the E-M agents
only (issue #16: k-means starts kept a "quadrant" fit with E-M (4) in 2 of 5 repeats)."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from lfd_segmentation.subgoals.em import EM_INITS, fit_em
from lfd_segmentation.subgoals.lightchain import ring_subgoals
from lfd_segmentation.subgoals.options import termination_sets_from_clusters


def _from_lights_ll(X, z, k):
    """Log likelihood of one E-M run started from the true lights (the 4th+ cluster: a light's
    half), the light-structured optimum the restarts must reach."""
    from sklearn.mixture import GaussianMixture
    lab = z.copy()
    for j in range(3, k):
        m = lab == (j - 3)
        lab[m & (X[:, 1] > np.median(X[m, 1]))] = j
    means = np.array([X[lab == j].mean(0) for j in range(k)])
    precs = np.array([np.linalg.inv(np.cov(X[lab == j].T)) for j in range(k)])
    gm = GaussianMixture(k, covariance_type="full", means_init=means, precisions_init=precs, reg_covar=1e-6,
                         weights_init=np.bincount(lab) / len(lab), random_state=0).fit(X)
    return float(gm.score(X) * len(X))


def test_restarts_reach_the_lights_optimum_and_sets_are_lights():
    """E-M (4) on Light-Chain-like subgoals: the kept fit is at least as likely as E-M started from
    the true lights, no set terminates (almost) everywhere, every light has a set of its own.
    (On these synthetic rings k-means starts pass too; the quadrant fit needs the agents' 10,000
    samples, benchmarks/subgoals_em_clusters.py.)"""
    X, z = ring_subgoals(np.random.default_rng(3), 200)
    em = fit_em(X, 4, restarts=10, seed=1)
    assert em.log_likelihood >= _from_lights_ll(X, z, 4) - 5.0
    sets = termination_sets_from_clusters(X, em.labels, em.means, em.covariances)
    cover = sets.contains(X)
    assert cover.mean(axis=0).max() < 0.5
    for c in range(3):   # a light's perfect set holds ~0.8 of its own light here (nearby lights of other colours)
        pure = [cover[:, j].any() and np.mean(z[cover[:, j]] == c) > 0.75 for j in range(4)]
        assert any(pure), (c, cover.mean(0))


def test_unknown_init_is_refused():
    X, _ = ring_subgoals(np.random.default_rng(0), 20)
    with pytest.raises(ValueError, match="init"):
        fit_em(X, 3, init="kmeans+")
    assert EM_INITS[0] == "random_from_data"


def test_em_init_changes_the_em_agents_only():
    """Same repeat with k-means starts and with random-point starts: the samples, the IGMM, the
    hand-coded and no-options agents are identical (E-M's seeds come from the repeat's stream, the
    starts only from them); ``lfd subgoals --em-init kmeans`` selects the old starts."""
    import argparse

    from lfd_segmentation.subgoals import cli
    from lfd_segmentation.subgoals.experiment import DEFAULT_SCALE, run_repeat
    cfg = dataclasses.replace(DEFAULT_SCALE, subgoal_samples=60, igmm_burn_in=10, igmm_samples=10, igmm_chains=1,
                              em_k=(3,), em_restarts=2, gestation_episodes=1, novel_tasks=2, episodes=1, repeats=1,
                              max_steps=200, option_check_trials=0, seed=4)
    new = run_repeat(cfg, 0)
    old = run_repeat(dataclasses.replace(cfg, em_init="kmeans"), 0)
    np.testing.assert_array_equal(new.samples, old.samples)
    np.testing.assert_array_equal(new.igmm_labels, old.igmm_labels)
    for name in ("none", "hand-coded", "IGMM"):
        np.testing.assert_array_equal(new.steps[name], old.steps[name])
    with pytest.raises(ValueError, match="em_init"):
        dataclasses.replace(cfg, em_init="nope").validate()
    p = argparse.ArgumentParser()
    cli.add_arguments(p)
    assert p.parse_args(["--out", "x", "--em-init", "kmeans"]).em_init == "kmeans"
