"""The sampler's conditional updates against exact answers (MNIW posterior, forward filtering,
blocked mode-sequence draws, MNIW draws and densities)."""
import itertools
import math

import numpy as np
import pytest
from scipy.stats import invwishart, matrix_normal

from lfd_segmentation import kernels, mniw


def _prior(d=2, m=2, nu=5.0):
    return mniw.MniwPrior(M=0.3 * np.ones((d, m)), K=2.0 * np.eye(m), nu=nu, S0=np.diag([1.5, 0.7]))


def test_mniw_posterior_matches_bayesian_linear_regression_with_known_sigma():
    """Given Sigma, vec(A) | data is Gaussian with precision (K + Sxx) kron Sigma^{-1}: compare its mean
    and the IW update with a brute-force computation on data from one mode."""
    rng = np.random.default_rng(0)
    A_true = np.array([[0.9, -0.2], [0.1, 0.8]])
    X = rng.standard_normal((200, 2))
    Y = X @ A_true.T + 0.3 * rng.standard_normal((200, 2))
    p = _prior()
    Z = np.hstack([X, Y])
    Mn, Sxx, nu, Sn = mniw.posterior(p, (Z.T @ Z)[None], np.array([200]))
    # brute force: prior vec(A) ~ N(vec(M), K^{-1} kron Sigma) (column-stacked), any Sigma
    Sig = np.array([[0.5, 0.1], [0.1, 0.3]])
    Si = np.linalg.inv(Sig)
    P0 = np.kron(p.K, Si)
    Pdata = np.kron(X.T @ X, Si)
    b = P0 @ p.M.T.reshape(-1) + (Si @ Y.T @ X).T.reshape(-1)
    mean = np.linalg.solve(P0 + Pdata, b)
    np.testing.assert_allclose(Mn[0], mean.reshape(2, 2).T, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(Sxx[0], p.K + X.T @ X)
    assert nu[0] == p.nu + 200
    # IW scale: S0 + sum of (y - Mn x)(y - Mn x)^T + (Mn - M) K (Mn - M)^T
    R = Y - X @ Mn[0].T
    D = Mn[0] - p.M
    np.testing.assert_allclose(Sn[0], p.S0 + R.T @ R + D @ p.K @ D.T, rtol=1e-10)
    # and it recovers the mode
    assert np.abs(Mn[0] - A_true).max() < 0.1


def test_mniw_draws_have_the_right_moments():
    rng = np.random.default_rng(1)
    p = _prior(nu=8.0)
    k = 20000
    Mn = np.tile(p.M, (k, 1, 1))
    Sxx = np.tile(p.K, (k, 1, 1))
    A, Sig = mniw.sample_mniw(rng, Mn, Sxx, np.full(k, p.nu), np.tile(p.S0, (k, 1, 1)))
    np.testing.assert_allclose(Sig.mean(0), p.S0 / (p.nu - 2 - 1), rtol=0.05, atol=0.01)
    np.testing.assert_allclose(A.mean(0), p.M, atol=0.03)
    # Var(A_ij) = E[Sigma_ii] (K^{-1})_jj
    np.testing.assert_allclose(A.var(0), np.outer(np.diag(p.S0) / (p.nu - 3), 1 / np.diag(p.K)), rtol=0.08)


def test_mniw_density_matches_scipy_and_single_kernels_agree():
    rng = np.random.default_rng(2)
    p = _prior()
    A = rng.standard_normal((2, 2))
    Sig = np.array([[0.8, 0.2], [0.2, 0.5]])
    ref = (invwishart.logpdf(Sig, df=p.nu, scale=p.S0)
           + matrix_normal.logpdf(A, mean=p.M, rowcov=Sig, colcov=np.linalg.inv(p.K)))
    ours = mniw.log_density(A[None], Sig[None], p.M[None], p.K[None], np.array([p.nu]), p.S0[None])[0]
    one = kernels.mniw_log_density_one(A, Sig, p.M, p.K, p.nu, p.S0)
    assert ours == pytest.approx(ref, rel=1e-10)
    assert one == pytest.approx(ref, rel=1e-10)
    Z = rng.standard_normal((30, 4))
    Mn1, Sxx1, Sn1 = np.empty((2, 2)), np.empty((2, 2)), np.empty((2, 2))
    nu1 = kernels.mniw_posterior_one(Z.T @ Z, 30.0, p.M, p.K, p.nu, p.S0, Mn1, Sxx1, Sn1)
    Mn, Sxx, nu, Sn = mniw.posterior(p, (Z.T @ Z)[None], np.array([30]))
    np.testing.assert_allclose(Mn1, Mn[0])
    np.testing.assert_allclose(Sn1, Sn[0])
    assert nu1 == nu[0]


def _brute_force(LL, eta, feats, starts):
    """Sum over every mode sequence of pi0 * prod pi * prod likelihood (uniform initial distribution)."""
    T = LL.shape[1]
    nf = len(feats)
    P = eta[np.ix_(feats, feats)]
    P = P / P.sum(1, keepdims=True)
    total = -np.inf
    post = {}
    for path in itertools.product(range(nf), repeat=T):
        lp = 0.0
        for t in range(T):
            lp += LL[feats[path[t]], t]
            if t in starts:
                lp += -math.log(nf)
            else:
                lp += math.log(P[path[t - 1], path[t]])
        post[path] = lp
        total = np.logaddexp(total, lp)
    return total, {k: math.exp(v - total) for k, v in post.items()}


def test_forward_marginal_likelihood_equals_enumeration_with_a_forced_break():
    rng = np.random.default_rng(3)
    LL = rng.normal(-3.0, 2.0, size=(4, 6))
    eta = rng.gamma(1.0, size=(4, 4)) + 3.0 * np.eye(4)
    feats = np.array([0, 2, 3])
    starts = np.array([0, 4])
    exact, _ = _brute_force(LL, eta, feats, set(starts.tolist()))
    got = kernels.forward_log_marginal(LL, eta, feats, 3, starts)
    assert got == pytest.approx(exact, rel=1e-12)
    # the shared-feature kernel's scaled forward pass gives the same value (no flip accepted: log_u = 0 > log_r)
    f = np.array([1, 0, 1, 1])
    counts = np.array([3, 0, 3, 3])
    movable = np.array([True, False, True, True])
    out = kernels.sample_shared_features(LL, eta, f.copy(), counts.copy(), 5, movable, starts,
                                         np.full(4, 1e9), exact, False)
    assert out == pytest.approx(exact, rel=1e-12)


def test_blocked_mode_sequence_draws_follow_the_exact_posterior():
    rng = np.random.default_rng(4)
    LL = rng.normal(-2.0, 1.0, size=(3, 5))
    eta = rng.gamma(1.0, size=(3, 3)) + 2.0 * np.eye(3)
    feats = np.array([0, 1, 2])
    starts = np.array([0, 3])
    _, post = _brute_force(LL, eta, feats, {0, 3})
    n = 40000
    counts = {}
    z = np.empty(5, np.int64)
    for u in rng.random((n, 5)):
        kernels.sample_mode_sequence(LL, eta, feats, 3, starts, u, z)
        counts[tuple(z)] = counts.get(tuple(z), 0) + 1
    tv = 0.5 * sum(abs(counts.get(k, 0) / n - v) for k, v in post.items())
    assert tv < 0.03, tv


def test_whitened_gaussian_log_likelihood_matches_direct_formula():
    from scipy.stats import multivariate_normal
    rng = np.random.default_rng(5)
    A = rng.standard_normal((2, 3, 4))
    S = np.array([np.eye(3) * 0.5 + 0.1, np.diag([0.2, 0.3, 0.9])])
    W = np.empty((2, 3, 7))
    logdet = np.empty(2)
    kernels.whitening(A, S, np.array([0, 1]), W, logdet)
    Z = rng.standard_normal((10, 7))
    out = np.empty((2, 10))
    kernels.gaussian_log_likelihoods(W, Z, logdet, 3, np.array([0, 1]), out)
    for k in range(2):
        ref = [multivariate_normal.logpdf(Z[t, 4:], A[k] @ Z[t, :4], S[k]) for t in range(10)]
        np.testing.assert_allclose(out[k], ref, rtol=1e-9)
