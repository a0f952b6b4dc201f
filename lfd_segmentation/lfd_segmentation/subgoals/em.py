"""Gaussian expectation-maximization with a given number of clusters K (thesis Sec. 3.2.4), the
baseline clustering of Sec. 3.4.1: run 10 times, keep the fit with the highest log likelihood,
hard-assign each point to its most responsible component.

The E-M itself is scikit-learn's ``GaussianMixture`` (full covariances; ``n_init`` restarts from
k-means++ initialisations, the best kept by likelihood; its E-step works with log-probabilities,
the "rescaling" the thesis mentions). A small ridge (``reg_covar``) keeps covariances positive
definite.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class EmResult:
    labels: np.ndarray       # (N,) hard assignments 0..K-1 (argmax responsibility)
    means: np.ndarray        # (K, d)
    covariances: np.ndarray  # (K, d, d)
    weights: np.ndarray      # (K,)
    log_likelihood: float    # ln p(X | mu, Sigma, pi) of the kept fit
    restarts: int
    seed: int

    @property
    def num_clusters(self) -> int:
        return int(self.means.shape[0])


def fit_em(X: np.ndarray, k: int, restarts: int = 10, seed: int = 0, max_iter: int = 200, tol: float = 1e-3,
           reg_covar: float = 1e-6) -> EmResult:
    from sklearn.mixture import GaussianMixture

    X = np.asarray(X, float)
    if X.ndim != 2:
        raise ValueError(f"E-M needs an N x d array, got shape {X.shape}")
    if not 1 <= k <= X.shape[0]:
        raise ValueError(f"E-M needs 1 <= K <= N (K = {k}, N = {X.shape[0]})")
    if restarts < 1:
        raise ValueError(f"restarts must be >= 1, got {restarts}")
    if not np.all(np.isfinite(X)):
        raise ValueError("E-M data contain NaN or infinite values")
    gm = GaussianMixture(n_components=int(k), covariance_type="full", n_init=int(restarts), max_iter=max_iter,
                         tol=tol, reg_covar=reg_covar, random_state=int(seed) % (2 ** 32))
    gm.fit(X)
    labels = gm.predict(X).astype(np.int64)
    return EmResult(labels=labels, means=gm.means_.copy(), covariances=gm.covariances_.copy(),
                    weights=gm.weights_.copy(), log_likelihood=float(gm.score(X) * X.shape[0]),
                    restarts=int(restarts), seed=int(seed))
