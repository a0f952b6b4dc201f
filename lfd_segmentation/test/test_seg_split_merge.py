"""Split-merge moves (Hughes, Fox, Sudderth 2012) with the likelihood on: the collapsed MNIW marginal
and the sequential-allocation proposal against brute force, and the two experiments of issue 11 (a
true split must be accepted, a duplicated mode must be merged)."""
import itertools
import math

import numpy as np
import pytest
from scipy.stats import invwishart, matrix_normal, multivariate_normal

from lfd_segmentation import SegmentationConfig, hamming_distance, kernels, mniw
from lfd_segmentation.preprocess import design
from lfd_segmentation.sampler import Chain


def _consts(p):
    d = p.d
    lmg = 0.25 * d * (d - 1) * math.log(math.pi) + sum(math.lgamma(0.5 * p.nu - 0.5 * j) for j in range(d))
    return p.M, p.K, float(p.nu), p.S0, float(np.linalg.slogdet(p.K)[1]), float(np.linalg.slogdet(p.S0)[1]), lmg


def _prior(d=2):
    return mniw.MniwPrior(M=0.2 * np.ones((d, d)), K=1.5 * np.eye(d), nu=d + 3.0, S0=np.diag(np.linspace(0.6, 1.4, d)))


def test_collapsed_marginal_equals_the_basic_marginal_likelihood_identity():
    """log p(Y | X) = log p(Y | X, A, Sigma) + log p(A, Sigma) - log p(A, Sigma | Y, X) at any (A, Sigma)."""
    rng = np.random.default_rng(0)
    p = _prior()
    Z = rng.standard_normal((9, 4))
    X, Y = Z[:, :2], Z[:, 2:]
    got = kernels.mniw_log_marginal(Z.T @ Z, 9.0, *_consts(p))
    Mn, Sxx, nun, Sn = mniw.posterior(p, (Z.T @ Z)[None], np.array([9]))
    for A, Sig in [(np.array([[0.3, -0.1], [0.2, 0.5]]), np.array([[0.7, 0.1], [0.1, 0.4]])), (Mn[0], np.eye(2))]:
        lik = sum(multivariate_normal.logpdf(Y[t], A @ X[t], Sig) for t in range(9))
        lp = invwishart.logpdf(Sig, df=p.nu, scale=p.S0) + matrix_normal.logpdf(A, p.M, Sig, np.linalg.inv(p.K))
        lq = invwishart.logpdf(Sig, df=nun[0], scale=Sn[0]) + matrix_normal.logpdf(A, Mn[0], Sig, np.linalg.inv(Sxx[0]))
        assert got == pytest.approx(lik + lp - lq, rel=1e-9)
    assert kernels.mniw_log_marginal(np.zeros((4, 4)), 0.0, *_consts(p)) == pytest.approx(0.0, abs=1e-12)


def test_sequential_allocation_scores_the_predictive_of_each_step_given_its_group_so_far():
    """Enumerate every allocation of 6 steps (anchors fixed): the proposal probabilities sum to one, and
    each equals the product over steps of p(y_t | group so far) x stickiness, normalised over the two groups
    (the quantity the first round got wrong: it scored the whole group's marginal, never updated)."""
    rng = np.random.default_rng(1)
    p = _prior()
    c = _consts(p)
    Zxy = rng.standard_normal((6, 4))
    steps = np.array([0, 5, 1, 2, 3, 4], np.int64)          # anchors 0 and 5 first, then in time order
    prev = np.array([-1, 5, 0, 2, 3, 4], np.int64)          # position in `steps` of each step's predecessor
    stick = 0.8

    def ml(idx):
        Z = Zxy[list(idx)]
        return kernels.mniw_log_marginal(Z.T @ Z, float(len(idx)), *c)

    total = 0.0
    for rest in itertools.product([0, 1], repeat=4):
        labels = np.array([0, 1, *rest], np.int64)
        logq, mla, mlb = kernels.sequential_allocation(Zxy, steps, prev, np.array([0, 1], np.int64), np.zeros(6),
                                                       labels.copy(), *c, stick, False, False)
        groups = {0: [steps[0]], 1: [steps[1]]}
        ref = 0.0
        for i in range(2, 6):
            w = []
            for g in (0, 1):
                lw = ml(groups[g] + [steps[i]]) - ml(groups[g])
                if prev[i] >= 0:
                    lw += math.log(stick if labels[prev[i]] == g else 1 - stick)
                w.append(lw)
            ref += w[labels[i]] - np.logaddexp(*w)
            groups[int(labels[i])].append(steps[i])
        assert logq == pytest.approx(ref, abs=1e-9)
        assert mla == pytest.approx(ml(groups[0]), abs=1e-9) and mlb == pytest.approx(ml(groups[1]), abs=1e-9)
        total += math.exp(logq)
    assert total == pytest.approx(1.0, abs=1e-9)
    # the rank-one (Sherman-Morrison) predictive updates stay exact over a long allocation
    Z = rng.standard_normal((400, 4)) * [1, 1, 3, 0.2]
    n = len(Z)
    labels = np.r_[0, 1, rng.integers(0, 2, n - 2)].astype(np.int64)
    order = np.r_[0, n - 1, np.arange(1, n - 1)].astype(np.int64)
    logq, _, _ = kernels.sequential_allocation(Z, order, np.full(n, -1, np.int64), np.array([0, 1], np.int64),
                                               np.zeros(n), labels.copy(), *c, stick, False, False)
    ref = 0.0
    S = [np.outer(Z[order[g]], Z[order[g]]) for g in (0, 1)]
    cnt = [1, 1]
    for i in range(2, n):
        zz = np.outer(Z[order[i]], Z[order[i]])
        w = [kernels.mniw_log_marginal(S[g] + zz, cnt[g] + 1.0, *c) - kernels.mniw_log_marginal(S[g], float(cnt[g]), *c)
             for g in (0, 1)]
        ref += w[labels[i]] - np.logaddexp(*w)
        S[labels[i]] = S[labels[i]] + zz
        cnt[labels[i]] += 1
    assert logq == pytest.approx(ref, abs=1e-7)


def test_mode_sequence_prior_is_a_normalised_dirichlet_multinomial():
    """sum over all mode sequences of p(z | F, gamma, kappa) = 1 (with a forced break), and one value
    against the Polya-urn product."""
    feats = np.array([1, 3, 4], np.int64)
    starts = np.array([0, 3], np.int64)
    gamma, kappa = 0.7, 2.5
    tot = 0.0
    for z in itertools.product(feats, repeat=5):
        tot += math.exp(kernels.log_mode_sequence_prior(np.array(z, np.int64), starts, feats, 6, gamma, kappa))
    assert tot == pytest.approx(1.0, abs=1e-10)
    z = np.array([1, 1, 3, 4, 4], np.int64)
    # chunk 1: 1/3 * p(1|1) * p(3|1); chunk 2: 1/3 * p(4|4); urn per row
    a = gamma + kappa
    s = 3 * gamma + kappa
    ref = (1 / 3) * (a / s) * (gamma / (s + 1)) * (1 / 3) * (a / s)
    assert math.exp(kernels.log_mode_sequence_prior(z, starts, feats, 6, gamma, kappa)) == pytest.approx(ref)


def _one_feature_chain(Ys, seed, z_of=None):
    """A chain (default settings) on the given (T, d) sequences with every step forced into feature 0 (or
    into the features ``z_of(i, T)`` gives), used by both experiments below. The prior's meanSigma is
    scaled by the variance of the first differences, as core.prepare does."""
    data = [design([Y], 1, False) for Y in Ys]
    cfg = SegmentationConfig(initial_blocks=1)
    diff_var = np.vstack([np.diff(Y, axis=0) for Y in Ys]).var(axis=0, ddof=1)
    ch = Chain(data, Ys[0].shape[1], cfg, seed=seed, S0_diag=diff_var)
    ch.F[:] = 0
    ch.alive[:] = False
    for i, s in enumerate(data):
        ch.z[i] = np.zeros(s.length, np.int64) if z_of is None else z_of(i, s.length)
        for k in np.unique(ch.z[i]):
            ch.F[i, k] = 1
            ch.alive[k] = True
    ch._sample_eta()
    ch._sample_theta()
    return ch


def _two_mode_sequences(rng, T=200):
    """3 sequences of 200 steps: the first half from one VAR(1) mode, the second from a clearly different one."""
    A = [np.array([[0.99, -0.12], [0.12, 0.99]]), np.array([[0.5, 0.0], [0.0, 0.5]])]
    Ys, truth = [], []
    for _ in range(3):
        y = [rng.standard_normal(2)]
        lab = []
        for t in range(T):
            k = int(t >= T // 2)
            y.append(A[k] @ y[-1] + 0.3 * rng.standard_normal(2))
            lab.append(k)
        Ys.append(np.array(y))
        truth.append(np.array(lab))
    return Ys, truth


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_true_split_is_proposed_well_and_accepted(seed):
    """Two clearly different modes forced into one feature: a split is accepted within a few proposals
    and it recovers the two modes (issue 11: before the fix, 0 of 300 proposals were accepted; now
    within 1-4 proposals, measured over 6 seeds)."""
    rng = np.random.default_rng(seed)
    Ys, truth = _two_mode_sequences(rng)
    ch = _one_feature_chain(Ys, seed)
    for _ in range(8):
        ch._split_merge()
        if ch.accept["split"][0]:
            break
    assert ch.accept["split"][0] == 1, ch.accept
    assert len(np.unique(np.concatenate(ch.z))) == 2
    # the sequential allocation is rough where a group has seen few steps; two blocked Gibbs updates
    # of (eta, theta, z) under the two features then recover the modes
    for _ in range(2):
        ch._sample_eta()
        ch._sample_theta()
        ch._sample_z()
    assert hamming_distance(truth, ch.z) < 0.05


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_duplicated_mode_is_merged(seed):
    """One VAR(1) mode split arbitrarily into two features (each sequence's first half one, second half
    the other), 3 x 500 steps: a merge is accepted within a few proposals. The reverse split's
    allocation must be as sticky as kappa ~ 100 makes the chain; with the first round's fixed
    stickiness of 0.9 it costs ~ 1500 log(0.9) and no merge was accepted in 12 proposals (measured)."""
    rng = np.random.default_rng(10 + seed)
    A = np.array([[0.95, -0.2], [0.2, 0.95]])
    Ys = []
    for _ in range(3):
        y = [rng.standard_normal(2)]
        for t in range(500):
            y.append(A @ y[-1] + 0.3 * rng.standard_normal(2))
        Ys.append(np.array(y))
    ch = _one_feature_chain(Ys, seed, z_of=lambda i, T: (np.arange(T) >= T // 2).astype(np.int64))
    for _ in range(12):
        ch._split_merge()
        if ch.accept["merge"][0]:
            break
    assert ch.accept["merge"][0] == 1, ch.accept
    assert all(len(np.unique(z)) == 1 for z in ch.z) and len({int(z[0]) for z in ch.z}) == 1
    assert int(ch.F.sum()) == 3
