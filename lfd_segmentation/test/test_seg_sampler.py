"""The whole sampler against ground truth: the IBP prior is left invariant, synthetic data from the
model's own generative process is recovered, a skill library is recognised, seeds reproduce."""
import functools

import numpy as np
import pytest

from lfd_data import DataError
from lfd_segmentation import SegmentationConfig, SkillLibrary, fit, hamming_distance
from lfd_segmentation.metrics import label_mapping
from lfd_segmentation.preprocess import design
from lfd_segmentation.sampler import Chain
from lfd_segmentation.synthetic import generate_bp_ar_hmm


@functools.lru_cache(maxsize=None)
def _ibp_nonempty_rows_moments(N, alpha, n=100000, seed=0):
    """Monte Carlo of the IBP (sequential construction) conditioned on no empty row."""
    rng = np.random.default_rng(seed)
    per, kp = [], []
    for _ in range(n):
        m, rows = [], []
        for i in range(1, N + 1):
            r = 0
            for k in range(len(m)):
                if rng.random() < m[k] / i:
                    m[k] += 1
                    r += 1
            new = rng.poisson(alpha / i)
            m += [1] * new
            rows.append(r + new)
        if min(rows) > 0:
            per.append(np.mean(rows))
            kp.append(len(m))
    return float(np.mean(per)), float(np.mean(kp))


def test_feature_moves_of_the_default_configuration_leave_the_ibp_prior_invariant():
    """Prior-sampling (Geweke-style) check on the default moves (data-driven births, a 50/50 mixture of a
    prior draw and a window posterior scored as the mixture): with the likelihood switched off, the
    shared-feature MH and the reversible-jump birth/death moves must sample the IBP prior (every object
    keeps >= 1 feature, as the likelihood requires). Only the IBP mass is raised, so that the check has
    power. (The first round's window-only birth gave 1.02 features per object against the exact 2.46.)"""
    seqs, _, _ = generate_bp_ar_hmm(T=40, features=[[0, 1], [1, 2], [0, 2]])
    data = [design([s], 1, False) for s in seqs]
    cfg = SegmentationConfig(ibp_mass=2.0)
    assert cfg.data_driven_birth
    per, kp = [], []
    for seed in (1, 2):
        ch = Chain(data, 2, cfg, seed=seed)
        for it in range(4000):
            ch._sample_features(ignore_likelihood=True)
            if it >= 200:
                per.append(ch.F.sum(1).mean())
                kp.append(int(np.sum(ch.counts > 0)))
        assert ch.accept["death"][0] > 1000
    exact_per, exact_k = _ibp_nonempty_rows_moments(3, 2.0, n=60000)
    assert np.mean(per) == pytest.approx(exact_per, abs=0.08)
    assert np.mean(kp) == pytest.approx(exact_k, abs=0.15)


@pytest.fixture(scope="module")
def synthetic():
    seqs, labels, params = generate_bp_ar_hmm(seed=1, T=300, d=2)
    return seqs, labels, params


@pytest.fixture(scope="module")
def synthetic_fit(synthetic):
    seqs, _, _ = synthetic
    return fit(seqs, SegmentationConfig(chains=2, iterations=150, seed=7, jobs=1))


def test_recovers_ground_truth_modes_and_the_unique_mode(synthetic, synthetic_fit):
    """5 sequences sharing 4 VAR modes in subsets, mode 4 only in sequence 0 (the model's own process)."""
    _, truth, _ = synthetic
    res = synthetic_fit
    est = res.sequence_labels
    assert hamming_distance(truth, est) <= 0.10
    mapping = label_mapping(truth, est)          # estimated label -> true label
    unique = [e for e, t in mapping.items() if t == 4]
    assert len(unique) == 1
    users = [i for i, lab in enumerate(est) if np.sum(lab == unique[0]) > 0]
    assert users == [0]
    assert res.num_modes == 5
    # every chain is summarised with its own seed and trace; the kept one has the best final log likelihood
    assert len(res.chains) == 2 and len({c.seed for c in res.chains}) == 2
    assert res.log_likelihood == max(c.log_likelihood for c in res.chains)
    assert all(len(c.log_likelihood_trace) == 150 for c in res.chains)


def test_same_seed_same_result_and_independent_of_worker_processes(synthetic, synthetic_fit):
    seqs, _, _ = synthetic
    again = fit(seqs, SegmentationConfig(chains=2, iterations=150, seed=7, jobs=2))   # two worker processes
    for a, b in zip(again.sequence_labels, synthetic_fit.sequence_labels):
        np.testing.assert_array_equal(a, b)
    assert again.log_likelihood == synthetic_fit.log_likelihood
    assert [c.seed for c in again.chains] == [c.seed for c in synthetic_fit.chains]
    other = fit(seqs[:2], SegmentationConfig(chains=1, iterations=20, seed=8, jobs=1))
    assert other.chains[0].seed != synthetic_fit.chains[0].seed


def test_library_modes_are_recognised_in_a_new_sequence(tmp_path):
    seqs, truth, (A, _) = generate_bp_ar_hmm(seed=2, T=300, d=2, features=[[0, 1, 2], [1, 2, 3], [0, 3], [0, 1, 2, 3]])
    first = fit(seqs, SegmentationConfig(chains=2, iterations=150, seed=3, jobs=1))
    assert hamming_distance(truth, first.sequence_labels) <= 0.10
    lib = SkillLibrary.from_fit(first)
    path = tmp_path / "lib.json"
    lib.save(str(path))
    lib = SkillLibrary.load(str(path))
    to_lib = {t: e for e, t in label_mapping(truth, first.sequence_labels).items()}   # true mode -> library id
    # a new demonstration made of known skills 0 and 2 (same dynamics)
    new, new_truth, _ = generate_bp_ar_hmm(seed=11, T=300, d=2, features=[[0, 2]], A=A)
    res = fit(new, SegmentationConfig(chains=2, iterations=100, seed=4, jobs=1), library=lib)
    expected = np.array([to_lib[t] for t in new_truth[0]])
    assert hamming_distance([expected], res.sequence_labels, match=False) <= 0.10
    assert all(m["from_library"] for m in res.model["modes"] if m["num_steps"] > 15)
    # re-saving after recognition keeps the library's unused skills
    merged = SkillLibrary.from_fit(res).merged_with(lib)
    assert set(lib.labels()) <= set(merged.labels())
    merged.save(str(tmp_path / "lib2.json"))
    assert SkillLibrary.load(str(tmp_path / "lib2.json")).labels() == merged.labels()


def test_library_file_errors_are_clear(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(DataError, match="not valid JSON"):
        SkillLibrary.load(str(bad))
    with pytest.raises(DataError, match="cannot read"):
        SkillLibrary.load(str(tmp_path / "missing.json"))
    bad.write_text('{"format": "something else"}')
    with pytest.raises(DataError, match="not a skill library"):
        SkillLibrary.load(str(bad))


def test_split_merge_moves_leave_the_prior_invariant():
    """The same prior-sampling check for the split-merge moves, run together with the default feature
    moves, the blocked mode-sequence draws and the transition-weight updates."""
    seqs, _, _ = generate_bp_ar_hmm(T=12, features=[[0, 1], [1, 2], [0, 2]])
    data = [design([s], 1, False) for s in seqs]
    cfg = SegmentationConfig(ibp_mass=2.0, sticky_kappa=2.0, split_merge=True)
    per, kp = [], []
    for seed in (1, 2):
        ch = Chain(data, 2, cfg, seed=seed)
        for it in range(4500):
            ch._sample_features(ignore_likelihood=True)
            ch.LL[:] = 0.0
            ch._sample_z()
            ch._split_merge(ignore_likelihood=True)
            ch._sample_eta()
            if it >= 200:
                per.append(ch.F.sum(1).mean())
                kp.append(int(np.sum(ch.counts > 0)))
        assert ch.accept["split"][0] > 60 and ch.accept["merge"][0] > 60
    exact_per, exact_k = _ibp_nonempty_rows_moments(3, 2.0, n=60000)
    assert np.mean(per) == pytest.approx(exact_per, abs=0.08)
    assert np.mean(kp) == pytest.approx(exact_k, abs=0.15)
