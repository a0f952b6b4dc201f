"""IGMM Gibbs sampler and E-M baseline (thesis Sec. 3.2.4-3.2.5, 3.4.1): ground-truth clusterings
and a Geweke (2004) joint-distribution check of the sampler."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.special import gammaln

from lfd_segmentation.metrics import hamming_distance
from lfd_segmentation.subgoals.em import fit_em
from lfd_segmentation.subgoals.igmm import NiwPrior, fit_igmm, gibbs_sweeps, log_joint
from lfd_segmentation.subgoals.lightchain import ring_subgoals


def _mixture(rng, means, covs, n):
    X = np.concatenate([rng.multivariate_normal(m, c, n) for m, c in zip(means, covs)])
    return X, np.repeat(np.arange(len(means)), n)


def _bayes_labels(X, means, covs):
    from scipy.stats import multivariate_normal
    return np.argmax(np.stack([multivariate_normal(m, c).logpdf(X) for m, c in zip(means, covs)], 1), 1)


def test_separable_clusters_found():
    rng = np.random.default_rng(1)
    means = [np.array([0.0, 0.0, 0.0]), np.array([8.0, 0.0, 1.0]), np.array([0.0, 8.0, -1.0])]
    covs = [np.eye(3), np.diag([2.0, 0.5, 1.0]), np.array([[1.0, 0.6, 0], [0.6, 1.0, 0], [0, 0, 0.5]])]
    X, z = _mixture(rng, means, covs, 150)
    r = fit_igmm(X, burn_in=100, samples=100, seed=3)
    assert r.num_clusters == 3
    assert hamming_distance(z, r.labels) < 0.01
    # the kept sample's score is the numpy re-computation of log p(c | alpha) + log p(X | c)
    assert r.best_log_joint == pytest.approx(log_joint(X, r.labels, r.alpha, r.prior), rel=1e-9, abs=1e-6)
    assert r.best_log_joint == pytest.approx(r.log_joint_trace.max())
    # posterior means of the clusters are close to the truth (matched by size ordering -> nearest)
    for m in means:
        assert np.min(np.linalg.norm(r.means - m, axis=1)) < 0.4
    em = fit_em(X, 3, restarts=10, seed=0)
    assert hamming_distance(z, em.labels) < 0.01


def test_overlapping_clusters_close_to_bayes_error():
    """Three unit Gaussians 3.5 apart (Bayes error about 7 %): 3 clusters in every chain, and the
    kept sample's Hamming distance within 5 points of the Bayes classifier's (E-M, told K, within 2)."""
    rng = np.random.default_rng(2)
    means = [np.array([0.0, 0.0]), np.array([3.5, 0.0]), np.array([1.75, 3.03])]
    covs = [np.eye(2)] * 3
    X, z = _mixture(rng, means, covs, 300)
    bayes = hamming_distance(z, _bayes_labels(X, means, covs))
    assert 0.05 < bayes < 0.1  # they do overlap
    for seed in range(3):
        r = fit_igmm(X, burn_in=300, samples=200, seed=seed)
        assert r.num_clusters == 3, (seed, np.bincount(r.labels))
        assert hamming_distance(z, r.labels) < bayes + 0.05
    em = fit_em(X, 3, restarts=10, seed=0)
    assert hamming_distance(z, em.labels) < bayes + 0.02


def test_single_gaussian_is_one_cluster():
    X = np.random.default_rng(3).normal(size=(400, 2)) @ np.array([[2.0, 0.0], [1.0, 0.5]])
    assert fit_igmm(X, burn_in=100, samples=100, seed=1).num_clusters == 1


def test_light_chain_like_rings_give_three_clusters():
    """Non-Gaussian clusters as in the Light-Chain experiment (a ring in the own light's two
    dimensions, differences of uniforms in the other four): 3 clusters, Hamming distance to the true
    light within the ambiguity of overlapping activation radii; the kept sample is the best of the
    chains, chain 0 being the single chain of the same seed."""
    for ds in range(2):
        X, z = ring_subgoals(np.random.default_rng(ds), 300)
        r = fit_igmm(X, burn_in=80, samples=80, seed=ds, chains=2)
        assert r.num_clusters == 3, (ds, np.bincount(r.labels))
        assert hamming_distance(z, r.labels) < 0.08
        assert len(r.chain_best_log_joints) == 2 and r.best_log_joint == max(r.chain_best_log_joints)
    one = fit_igmm(X, burn_in=80, samples=80, seed=ds, chains=1)
    assert one.best_log_joint == r.chain_best_log_joints[0]


def test_bad_input_is_refused():
    with pytest.raises(ValueError, match="NaN"):
        fit_igmm(np.array([[0.0, np.nan], [1.0, 2.0]]), 1, 1)
    with pytest.raises(ValueError, match="N x d"):
        fit_igmm(np.zeros(5), 1, 1)
    with pytest.raises(ValueError, match="chains"):
        fit_igmm(np.zeros((5, 2)), 1, 1, chains=0)
    with pytest.raises(ValueError, match="K"):
        fit_em(np.zeros((3, 2)), 4)


def _crp(rng, alpha, n):
    labels = np.zeros(n, np.int64)
    counts = [1]
    for i in range(1, n):
        p = np.array(counts + [alpha], float)
        k = rng.choice(len(p), p=p / p.sum())
        if k == len(counts):
            counts.append(1)
        else:
            counts[k] += 1
        labels[i] = k
    return labels


def _sample_data(rng, labels, prior: NiwPrior):
    """X | c under the NIW model: per cluster Sigma ~ IW(Psi0, nu0) (integer nu0: the inverse of a
    sum of nu0 Gaussian outer products with covariance Psi0^-1), mu ~ N(mu0, Sigma / kappa0)."""
    d = prior.mu0.size
    nu = int(prior.nu0)
    assert nu == prior.nu0
    Lw = np.linalg.cholesky(np.linalg.inv(prior.psi0))
    X = np.zeros((labels.size, d))
    for k in np.unique(labels):
        Z = rng.standard_normal((nu, d)) @ Lw.T
        S = np.linalg.inv(Z.T @ Z)
        L = np.linalg.cholesky(S)
        mu = prior.mu0 + L @ rng.standard_normal(d) / np.sqrt(prior.kappa0)
        m = labels == k
        X[m] = mu + rng.standard_normal((int(m.sum()), d)) @ L.T
    return X


def test_geweke_joint_distribution():
    """Geweke's check: the successive-conditional simulator (draw X | c, then one Gibbs sweep of
    (c, alpha) | X) must leave the prior of (c, alpha) invariant, so its number of clusters and its
    alpha must match direct prior draws (alpha ~ Gamma, c ~ CRP(alpha))."""
    rng = np.random.default_rng(11)
    n, M = 6, 2500
    prior = NiwPrior(mu0=np.zeros(2), kappa0=0.5, nu0=4.0, psi0=np.eye(2), alpha_a=2.0, alpha_b=2.0)
    k_mc, a_mc = np.zeros(M), np.zeros(M)
    for m in range(M):
        a = rng.gamma(prior.alpha_a, 1.0 / prior.alpha_b)
        a_mc[m] = a
        k_mc[m] = _crp(rng, a, n).max() + 1
    alpha = rng.gamma(prior.alpha_a, 1.0 / prior.alpha_b)
    labels = _crp(rng, alpha, n)
    k_sc, a_sc = np.zeros(M), np.zeros(M)
    for m in range(M):
        X = _sample_data(rng, labels, prior)
        labels, alpha = gibbs_sweeps(X, labels, alpha, prior, 1, seed=int(rng.integers(2 ** 31)))
        k_sc[m], a_sc[m] = labels.max() + 1, alpha

    def batch_se(x, b=50):
        xb = x[: x.size // b * b].reshape(b, -1).mean(1)
        return xb.std(ddof=1) / np.sqrt(b)

    for sc, mc in ((k_sc, k_mc), (a_sc, a_mc), ((k_sc == 1).astype(float), (k_mc == 1).astype(float))):
        se = np.hypot(batch_se(sc), mc.std(ddof=1) / np.sqrt(M))
        assert abs(sc.mean() - mc.mean()) < 4 * se, (sc.mean(), mc.mean(), se)
    # sanity of the reference: E[K] under the CRP with alpha ~ Gamma(2, 2) for n = 6
    assert 2.0 < k_mc.mean() < 3.0


def test_log_joint_crp_term():
    # all points in one cluster vs. all apart: the CRP part is log(alpha) + lgamma(n) vs n log(alpha)
    prior = NiwPrior(mu0=np.zeros(1), kappa0=1.0, nu0=3.0, psi0=np.eye(1))
    X = np.array([[0.0], [0.1], [0.2]])
    a = 0.7
    one = log_joint(X, np.zeros(3, int), a, prior)
    apart = log_joint(X, np.arange(3), a, prior)
    base = gammaln(a) - gammaln(3 + a)
    # single-point clusters: marginal of one point is the prior predictive (a Student-t)
    from scipy.stats import t as student_t
    df = prior.nu0
    scale = np.sqrt(prior.psi0[0, 0] * (prior.kappa0 + 1) / (prior.kappa0 * df))
    lp1 = student_t(df, 0.0, scale).logpdf(X[:, 0]).sum()
    assert apart == pytest.approx(base + 3 * np.log(a) + lp1, rel=1e-9)
    assert one - (base + np.log(a) + gammaln(3)) < lp1 + 10  # finite and comparable
