"""Light-Chain domain, Fourier bases, termination sets, agents and the experiment command
(thesis Sec. 3.4.1, 3.5)."""
from __future__ import annotations

import argparse
import dataclasses
import json
import math

import numpy as np
import pytest

from lfd_segmentation.subgoals import agents, fourier, lightchain
from lfd_segmentation.subgoals.options import hand_coded_light_chain, in_set, termination_sets_from_clusters


def test_fourier_bases():
    C = fourier.full_coefficients(3, 4)
    D = fourier.decoupled_coefficients(5, 6)
    assert C.shape == (256, 4) and D.shape == (31, 6)
    assert np.all((D != 0).sum(1) <= 1)
    rng = np.random.default_rng(0)
    out = np.zeros(256)
    for _ in range(20):
        s = np.r_[rng.uniform(size=2), rng.integers(0, 2, size=2)].astype(float)
        fourier.features_xy_flags(3, s, out)
        np.testing.assert_allclose(out, fourier.features_np(C, s), atol=1e-12)
        g = np.zeros(31)
        x = rng.uniform(size=6)
        fourier.features(D, x, g)
        np.testing.assert_allclose(g, fourier.features_np(D, x), atol=1e-12)
    sc = fourier.learning_rate_scaling(C)
    assert sc[0] == 1.0 and sc[1] == 1.0 and sc[-1] == pytest.approx(1 / 6.0)


def _run_steps(state, beacons, actions, seed=0):
    agents._seed(seed)
    first = np.zeros(3, np.int64)
    out = []
    for a in actions:
        out.append(lightchain.step(state, a, beacons, first))
    return out, first


def test_moves_are_noisy_unit_steps_stopped_by_walls():
    beacons = np.array([[9.5, 9.5], [9.5, 0.5], [0.5, 9.5]])
    agents._seed(3)
    first = np.zeros(3, np.int64)
    for a, axis, sign in ((0, 1, 1), (1, 1, -1), (2, 0, 1), (3, 0, -1)):
        for _ in range(50):
            st = np.array([5.0, 5.0, 0.0, 0.0])
            lightchain.step(st, a, beacons, first)
            d = (st[axis] - 5.0) * sign
            assert 0.9 <= d <= 1.1 and st[1 - axis] == 5.0
    st = np.array([9.8, 0.2, 0.0, 0.0])
    lightchain.step(st, 2, beacons, first)
    assert st[0] == 10.0
    lightchain.step(st, 1, beacons, first)
    assert st[1] == 0.0


def test_chain_activation_reward_and_salience():
    # primary at (2, 5), secondary at (5, 5), goal at (8, 5); the agent walks east along y = 5
    beacons = np.array([[2.0, 5.0], [5.0, 5.0], [8.0, 5.0]])
    # goal first: no reward without the chain
    st = np.array([7.0, 5.0, 0.0, 0.0])
    (r, done, sal), = _run_steps(st, beacons, [2])[0]
    assert (r, done, sal) == (-1.0, False, -1)
    st = np.array([0.5, 5.0, 0.0, 0.0])
    res, first = _run_steps(st, beacons, [2] * 12)
    sal = [s for _, _, s in res]
    assert sal[0] == 0 and st[2] >= 0  # within 1 of the primary after one step
    assert res[-1][1] or any(d for _, d, _ in res)
    k_goal = next(i for i, (_, d, _) in enumerate(res) if d)
    assert res[k_goal][0] == 100.0 and sal[k_goal] == 2
    assert sorted(s for s in sal[:k_goal + 1] if s >= 0) == [0, 1, 2]  # each beacon salient once
    assert all(r == -1.0 for r, _, _ in res[:k_goal])
    # the primary's clock runs out after 30 steps: then the secondary does not activate
    st = np.array([2.0, 4.0, 0.0, 0.0])
    _run_steps(st, beacons, [0])  # activate the primary
    assert st[2] == 30
    st[0], st[1] = 2.0, 9.0
    _run_steps(st, beacons, [0] * 30)
    assert st[2] == 0
    st[0], st[1] = 5.0, 3.2
    res, _ = _run_steps(st, beacons, [0])
    assert st[3] == 0 and res[0][2] == -1


def test_termination_sets_from_clusters_and_hand_coded():
    rng = np.random.default_rng(0)
    X = np.concatenate([rng.normal([0, 0], [1, 3], (200, 2)), rng.normal([10, 0], 1, (200, 2))])
    labels = np.repeat([0, 1], 200)
    means = np.array([X[:200].mean(0), X[200:].mean(0)])
    covs = np.array([np.cov(X[:200].T), np.cov(X[200:].T)])
    ts = termination_sets_from_clusters(X, labels, means, covs)
    D = ts.distances(X)
    assert np.all(D[labels == 0, 0] <= ts.radii[0] + 1e-12) and np.all(D[labels == 1, 1] <= ts.radii[1] + 1e-12)
    assert D[labels == 0, 0].max() == pytest.approx(ts.radii[0])
    assert not ts.contains(np.array([[5.0, 0.0]])).any()
    for x in X[:50]:
        assert in_set(0, x, ts.means, ts.precisions, ts.radii) == ts.contains(x)[0, 0]
    hc = hand_coded_light_chain()
    task = lightchain.random_task(rng)
    xy = rng.uniform(0, 10, (2000, 2))
    A = lightchain.agent_space_np(xy, task.lights)
    near = np.linalg.norm(xy[:, None, :] - task.lights[None], axis=2) <= 1.0
    np.testing.assert_array_equal(hc.contains(A), near)
    assert near.any()


def test_salient_samples_lie_within_one_unit_of_their_light():
    from lfd_segmentation.subgoals.experiment import ExperimentConfig, collect_subgoals
    cfg = ExperimentConfig(subgoal_samples=300)
    S, episodes = collect_subgoals(cfg, np.random.default_rng(4))
    assert episodes >= 10 and S.shape == (300, 7)
    c = S[:, 6].astype(int)
    d = np.hypot(S[np.arange(300), c], S[np.arange(300), 3 + c])
    assert np.all(d <= 1.0 + 1e-9)
    assert set(c) == {0, 1, 2}


def test_top_level_learns_and_options_learn_off_policy():
    rng = np.random.default_rng(7)
    first, last = [], []
    for i in range(4):
        w = agents.new_top_weights(0)
        steps, _ = agents.run(lightchain.random_task(rng), 10, 100 + i, agents.NO_OPTIONS, w)
        first.append(steps[0])
        last.append(steps[5:].mean())
    assert np.mean(last) < np.mean(first) / 3
    sets = hand_coded_light_chain()
    w_opt = agents.new_option_weights(3)
    untrained = agents.option_success(w_opt, sets, 300, seed=1).mean()
    for g in range(100):  # the thesis' gestation: options learn, cannot be invoked
        agents.run(lightchain.random_task(rng), 1, 500 + g, agents.WITH_OPTIONS, agents.new_top_weights(3), w_opt, sets,
                   learn_options=True)
    trained = agents.option_success(w_opt, sets, 300, seed=1)
    assert trained.mean() > untrained + 0.15, (trained, untrained)
    with pytest.raises(ValueError, match="termination sets"):
        agents.run(lightchain.random_task(rng), 1, 0, agents.WITH_OPTIONS, agents.new_top_weights(2),
                   agents.new_option_weights(2), sets)


def test_experiment_command_writes_figures_and_table(tmp_path):
    """The experiment end to end at a tiny scale, its repeats in 2 worker processes (--jobs 2): the
    same results as one process."""
    from lfd_segmentation.subgoals import cli
    from lfd_segmentation.subgoals.experiment import DEFAULT_SCALE, _progress_total, run_experiment
    cfg = dataclasses.replace(DEFAULT_SCALE, subgoal_samples=40, igmm_burn_in=10, igmm_samples=10, igmm_chains=2,
                              em_k=(2, 3), em_restarts=2, gestation_episodes=3, novel_tasks=2, episodes=3, repeats=2,
                              max_steps=1500, option_check_trials=10, seed=5)
    ticks = []
    s = run_experiment(cfg, str(tmp_path), lambda r, text: ticks.append(r), jobs=2)
    assert len(ticks) == _progress_total(cfg) and set(ticks) == {0, 1}
    one = run_experiment(cfg, None, None, jobs=1)
    for x in (s, one):
        x.pop("seconds_per_repeat")
        x.pop("table")
    assert json.dumps(s, sort_keys=True) == json.dumps(one, sort_keys=True)
    per = one["agents"]["none"]["final_mean_per_repeat"]
    assert per[0] != per[1]   # two different repeats, not one twice
    with pytest.raises(ValueError, match="jobs"):
        run_experiment(cfg, None, None, jobs=0)
    for f in ("fig3_2_igmm_clusters.png", "fig3_3a_agents.png", "fig3_3b_em_k.png", "table.md", "results.json", "steps.npz"):
        assert (tmp_path / f).stat().st_size > 0
    res = json.loads((tmp_path / "results.json").read_text())
    assert set(res["agents"]) == {"none", "hand-coded", "IGMM", "E-M (2)", "E-M (3)"}
    for a in res["agents"].values():
        m = a["cumulative_mean"]
        assert len(m) == 3 and all(b >= x for x, b in zip(m, m[1:]))
    steps = np.load(tmp_path / "steps.npz")["steps_none"]
    assert steps.shape == (2, 2, 3) and np.all(steps >= 1) and np.all(steps <= cfg.max_steps)
    assert "IGMM clusters per repeat" in (tmp_path / "table.md").read_text()
    p = argparse.ArgumentParser()
    cli.add_arguments(p)
    assert cli.run(p.parse_args(["--out", str(tmp_path), "--repeats", "0"])) == 2
    assert cli.run(p.parse_args(["--out", str(tmp_path), "--em-k", "2", "4"])) == 2
    assert cli.run(p.parse_args(["--out", str(tmp_path), "--jobs", "0"])) == 2

