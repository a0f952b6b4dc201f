"""Matrix-normal inverse-Wishart (MNIW) prior of the VAR(r) motion categories (Fox et al. 2014, Sec. 3.2).

A motion category (mode) k has ``y_t = A_k x_t + e_t``, ``e_t ~ N(0, Sigma_k)``, where ``x_t``
stacks the r previous observations (and a constant 1 when the model is affine). Prior:
``Sigma_k ~ IW(nu, S0)``, ``A_k | Sigma_k ~ MN(M, Sigma_k, K^{-1})``. Given the statistics
``Sxx = sum x x^T``, ``Syx = sum y x^T``, ``Syy = sum y y^T`` of the steps assigned to k, the
posterior is MNIW with

    Sxx' = Sxx + K,  Syx' = Syx + M K,  Syy' = Syy + M K M^T,
    M' = Syx' Sxx'^{-1},  S' = S0 + Syy' - M' Syx'^T,  nu' = nu + n.

Everything is batched over a leading mode axis.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class MniwPrior:
    M: np.ndarray    # (d, m)
    K: np.ndarray    # (m, m) column precision of A
    nu: float
    S0: np.ndarray   # (d, d)

    @property
    def d(self) -> int:
        return self.M.shape[0]

    @property
    def m(self) -> int:
        return self.M.shape[1]


def posterior(prior: MniwPrior, S: np.ndarray, n: np.ndarray):
    """MNIW posterior parameters from stacked statistics ``S[k] = sum [x; y][x; y]^T`` ((k, m+d, m+d)).

    Returns ``(Mn, Sxx_n, nu_n, Sn)`` with shapes (k, d, m), (k, m, m), (k,), (k, d, d).
    """
    m = prior.m
    Sxx = S[:, :m, :m] + prior.K
    MK = prior.M @ prior.K
    Syx = S[:, m:, :m] + MK
    Syy = S[:, m:, m:] + MK @ prior.M.T
    Mn = np.linalg.solve(Sxx, np.swapaxes(Syx, 1, 2))  # Sxx^{-1} Syx^T  (k, m, d)
    Mn = np.swapaxes(Mn, 1, 2)
    Sn = prior.S0 + Syy - Mn @ np.swapaxes(Syx, 1, 2)
    Sn = 0.5 * (Sn + np.swapaxes(Sn, 1, 2))
    return Mn, Sxx, prior.nu + np.asarray(n, float), Sn


def sample_mniw(rng: np.random.Generator, Mn, Sxx, nu, Sn):
    """Draw ``(A, Sigma)`` from MNIW(Mn, Sxx^{-1}, nu, Sn), batched over the first axis.

    ``Sigma^{-1} ~ Wishart(nu, Sn^{-1})`` by the Bartlett decomposition, then
    ``A = Mn + chol(Sigma) Z chol(Sxx^{-1})^T`` with Z standard normal.
    """
    k, d, m = Mn.shape
    C = np.linalg.cholesky(np.linalg.inv(Sn))                      # (k, d, d)
    B = np.zeros((k, d, d))
    dof = np.asarray(nu, float)[:, None] - np.arange(d)[None, :]
    B[:, np.arange(d), np.arange(d)] = np.sqrt(rng.chisquare(dof))
    il = np.tril_indices(d, -1)
    B[:, il[0], il[1]] = rng.standard_normal((k, len(il[0])))
    CB = C @ B
    Winv_chol = np.linalg.inv(CB)                                  # Sigma = (CB CB^T)^{-1} = CB^{-T} CB^{-1}
    Sigma = np.swapaxes(Winv_chol, 1, 2) @ Winv_chol
    Sigma = 0.5 * (Sigma + np.swapaxes(Sigma, 1, 2))
    Ls = np.linalg.cholesky(Sigma)
    Lx = np.linalg.cholesky(np.linalg.inv(Sxx))
    Z = rng.standard_normal((k, d, m))
    A = Mn + Ls @ Z @ np.swapaxes(Lx, 1, 2)
    return A, Sigma


def log_density(A, Sigma, Mn, Sxx, nu, Sn) -> np.ndarray:
    """log MNIW(A, Sigma; Mn, Sxx^{-1}, nu, Sn) (batched), used in the data-driven birth ratio."""
    from scipy.special import multigammaln
    k, d, m = Mn.shape
    nu = np.asarray(nu, float)
    _, logdet_S = np.linalg.slogdet(Sn)
    _, logdet_Sig = np.linalg.slogdet(Sigma)
    _, logdet_Sxx = np.linalg.slogdet(Sxx)
    Sig_inv = np.linalg.inv(Sigma)
    tr_iw = np.trace(Sn @ Sig_inv, axis1=1, axis2=2)
    log_iw = (0.5 * nu * logdet_S - 0.5 * nu * d * np.log(2.0) - np.array([multigammaln(0.5 * v, d) for v in nu])
              - 0.5 * (nu + d + 1) * logdet_Sig - 0.5 * tr_iw)
    D = A - Mn
    quad = np.trace(Sig_inv @ D @ Sxx @ np.swapaxes(D, 1, 2), axis1=1, axis2=2)
    log_mn = -0.5 * d * m * np.log(2 * np.pi) + 0.5 * d * logdet_Sxx - 0.5 * m * logdet_Sig - 0.5 * quad
    return log_iw + log_mn


def whitening(A, Sigma):
    """``W = L^{-1} [-A, I]`` and ``log|Sigma|`` for the compiled log-likelihood kernel."""
    k, d, m = A.shape
    L = np.linalg.cholesky(Sigma)
    Linv = np.linalg.inv(L)
    W = np.concatenate([-(Linv @ A), Linv], axis=2)
    logdet = 2.0 * np.sum(np.log(np.diagonal(L, axis1=1, axis2=2)), axis=1)
    return np.ascontiguousarray(W), logdet
