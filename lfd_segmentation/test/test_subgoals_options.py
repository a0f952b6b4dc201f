"""Which clusters become options (options.option_sets_from_clusters): degenerate clusters (fewer
than d + 1 samples) and redundant ones (every sample inside another option's termination set) do
not; the clusters of the latent options do, also when one of them is split (over-segmentation,
thesis Sec. 3.3), and so does a genuine extra cluster."""
from __future__ import annotations

import numpy as np

from lfd_segmentation.metrics import hamming_distance
from lfd_segmentation.subgoals.igmm import fit_igmm, niw_posterior_means, niw_prior_from_data
from lfd_segmentation.subgoals.lightchain import agent_space_np, ring_subgoals
from lfd_segmentation.subgoals.options import option_sets_from_clusters, termination_sets_from_clusters


def _select(X, labels, **kw):
    m, c = niw_posterior_means(X, labels, niw_prior_from_data(X))
    return option_sets_from_clusters(X, labels, m, c, **kw), termination_sets_from_clusters(X, labels, m, c)


def test_core_and_outlier_clusters_are_not_options_the_lights_are():
    rng = np.random.default_rng(0)
    X, z = ring_subgoals(rng, 600)
    labels = z.copy()
    core = np.all(np.abs(X) < 2.5, axis=1)          # tasks with all three lights close: samples of several lights
    assert 10 < core.sum() < 100 and len(set(z[core])) >= 2
    labels[core] = 3
    labels[np.flatnonzero(~core)[0]] = 4             # a one-sample cluster
    far = 20.0 + rng.normal(0.0, 0.5, (5, 6))        # 5 samples away from everything: covered by nothing
    X = np.concatenate([X, far])
    labels = np.concatenate([labels, np.full(5, 5)])
    sel, full = _select(X, labels)
    assert sel.kept == (0, 1, 2)
    assert sel.redundant == (3,) and sel.degenerate == (4, 5)
    assert sel.sizes[5] == 5 and sel.sets.count == 3
    for i, k in enumerate(sel.kept):                 # the kept sets are the clusters' own (unchanged radii)
        np.testing.assert_array_equal(sel.sets.means[i], full.means[k])
        assert sel.sets.radii[i] == full.radii[k]
    # the rule is not vacuous: a light's cluster has most of its samples outside the other options' sets
    inside = full.contains(X)
    for k in range(3):
        others = [j for j in range(3) if j != k]
        assert inside[labels == k][:, others].any(axis=1).mean() < 0.5
    # with min_points 1 nothing is degenerate: the far cluster is an option (covered by no other set),
    # the one-sample cluster is redundant (its sample lies in its light's set)
    sel1, _ = _select(X, labels, min_points=1)
    assert sel1.kept == (0, 1, 2, 5) and sel1.redundant == (3, 4) and sel1.degenerate == ()


def test_split_light_and_genuine_extra_cluster_stay_options():
    """Over-segmentation (a light's cluster split in two along a broad dimension) still gives
    separable options: both halves stay; a fourth, distinct cluster is an option too."""
    rng = np.random.default_rng(1)
    X, z = ring_subgoals(rng, 500)
    labels = z.copy()
    labels[(z == 0) & (X[:, 1] > 0)] = 3             # red samples north of the green light: a half of red
    extra = np.array([5.0, -5.0, 5.0, -5.0, 5.0, -5.0]) + rng.normal(0.0, 0.3, (40, 6))
    X = np.concatenate([X, extra])
    labels = np.concatenate([labels, np.full(40, 4)])
    sel, _ = _select(X, labels)
    assert sel.kept == (0, 1, 2, 3, 4) and sel.redundant == () and sel.degenerate == ()


def test_no_cluster_large_enough_keeps_the_largest():
    X = np.random.default_rng(2).normal(size=(9, 6))
    sel, _ = _select(X, np.array([0, 0, 0, 0, 1, 1, 2, 2, 2]))
    assert sel.kept == (0,) and sel.degenerate == (1, 2) and sel.sets.count == 1


def _task_rings(rng, tasks, episodes):
    """As the experiment collects them: ``episodes`` episodes per task, so every task gives that many
    samples per light (uniform in its activation disc) with the same offsets to the other lights."""
    X, z = [], []
    for _ in range(tasks):
        lights = rng.uniform(0.0, 10.0, size=(3, 2))
        for _ in range(episodes):
            for c in range(3):
                r, th = np.sqrt(rng.uniform(0.0, 1.0)), rng.uniform(0.0, 2 * np.pi)
                X.append(agent_space_np(lights[c] + r * np.array([np.cos(th), np.sin(th)]), lights)[0])
                z.append(c)
    return np.array(X), np.array(z)


def test_igmm_extra_cluster_is_redundant_and_the_options_are_the_lights():
    """End to end on subgoals of 300 tasks x 10 episodes: the IGMM keeps a fourth, small cluster (the
    samples of a few tasks, which share their offsets to the other lights), the rule makes it no
    option, and the three options are the lights' clusters (Hamming distance to the light on their
    samples)."""
    X, z = _task_rings(np.random.default_rng(1), 300, 10)
    r = fit_igmm(X, burn_in=60, samples=60, seed=0, chains=2)
    sel = option_sets_from_clusters(X, r.labels, r.means, r.covariances)
    assert r.num_clusters > 3 and sel.sets.count == 3, (np.bincount(r.labels), sel.kept, sel.redundant)
    on = np.isin(r.labels, sel.kept)
    assert sel.redundant and sel.degenerate == ()
    assert on.mean() > 0.98
    assert hamming_distance(z[on], r.labels[on]) < 0.08
    small = r.labels == sel.redundant[0]
    task = np.arange(z.size) // 30     # 10 episodes x 3 lights per task
    # the extra cluster is a group of a few tasks (about 10 samples of a light each), not a split of a light
    assert small.sum() >= 5 * len(set(task[small])), (small.sum(), len(set(task[small])))


def test_one_episode_per_task_gives_three_clusters():
    """The same number of subgoals from 3,000 tasks x 1 episode (independent draws over the task
    distribution, the experiment's default): the IGMM keeps exactly the three lights' clusters."""
    X, z = _task_rings(np.random.default_rng(1), 3000, 1)
    r = fit_igmm(X, burn_in=60, samples=60, seed=0, chains=2)
    sel = option_sets_from_clusters(X, r.labels, r.means, r.covariances)
    assert r.num_clusters == 3 and sel.kept == (0, 1, 2), np.bincount(r.labels)
    assert hamming_distance(z, r.labels) < 0.08


def test_experiment_applies_the_rule_to_the_igmm_only():
    """In a repeat, the IGMM agent gets the options the rule keeps (every cluster with the rule off,
    ``lfd subgoals --igmm-all-clusters``); E-M keeps its K clusters, the rule's verdict is reported."""
    import argparse
    import dataclasses

    from lfd_segmentation.subgoals import cli
    from lfd_segmentation.subgoals.experiment import DEFAULT_SCALE, run_repeat
    cfg = dataclasses.replace(DEFAULT_SCALE, subgoal_samples=60, igmm_burn_in=10, igmm_samples=10, igmm_chains=1,
                              em_k=(3, 6), em_restarts=1, gestation_episodes=1, novel_tasks=1, episodes=1, repeats=1,
                              max_steps=200, option_check_trials=0, seed=2)
    on = run_repeat(cfg, 0)
    sel = on.igmm_options
    assert sorted(sel.kept + sel.degenerate + sel.redundant) == list(range(on.igmm_clusters))
    assert on.sets["IGMM"].count == len(sel.kept) and on.sets["E-M (6)"].count == 6
    assert set(on.em_rule) == {3, 6}
    off = run_repeat(dataclasses.replace(cfg, igmm_option_rule=False), 0)
    assert off.sets["IGMM"].count == off.igmm_clusters == on.igmm_clusters
    p = argparse.ArgumentParser()
    cli.add_arguments(p)
    assert p.parse_args(["--out", "x", "--igmm-all-clusters"]).igmm_all_clusters
