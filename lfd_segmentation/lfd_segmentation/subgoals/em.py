"""Gaussian expectation-maximization with a given number of clusters K (thesis Sec. 3.2.4), the
baseline clustering of Sec. 3.4.1: run 10 times, keep the fit with the highest log likelihood,
hard-assign each point to its most responsible component.

The E-M itself is scikit-learn's ``GaussianMixture`` (full covariances; its E-step works with
log-probabilities, the "rescaling" the thesis mentions). A small ridge (``reg_covar``) keeps
covariances positive definite.

Initialisation of the restarts (the thesis is silent; chosen here, issue #16): each restart starts
from K distinct data points drawn at random as the means (``init="random_from_data"``), so the 10
restarts explore different local optima, as the thesis' "E-M can get stuck in local minima, we run
it 10 times" presumes. scikit-learn's default, a converged k-means partition per restart, was used
before and is not: on the Light-Chain subgoals k-means (Euclidean, dominated by the four broad
distances to the other lights) lands in nearly the same "quadrant" partition in every restart,
and E-M started there stays there. With K = 4 (seed 0) that happened in 2 of 5 repeats: the kept
fit's log likelihood was -153,230 (repeat 1) and -152,957 (repeat 3), 19,000 nats below the
light-structured optimum that random-point starts reach (-134,202 and -133,962; E-M started from
the true lights converges to the same), and its four termination sets each held 88-92 % of all
samples, so E-M (4) options were no better than none (3771 +- 704 steps against 972 +- 96 now;
README). Random-point starts reach, within 20 nats or above, the fit of E-M started from the true
lights for every K = 2..6 in all 5 repeats (``benchmarks/subgoals_em_clusters.py``).
``init="kmeans"`` gives the old behaviour.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


EM_INITS = ("random_from_data", "kmeans", "k-means++", "random")   # scikit-learn's init_params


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
           reg_covar: float = 1e-6, init: str = "random_from_data") -> EmResult:
    from sklearn.mixture import GaussianMixture
    from threadpoolctl import threadpool_limits

    X = np.asarray(X, float)
    if X.ndim != 2:
        raise ValueError(f"E-M needs an N x d array, got shape {X.shape}")
    if not 1 <= k <= X.shape[0]:
        raise ValueError(f"E-M needs 1 <= K <= N (K = {k}, N = {X.shape[0]})")
    if init not in EM_INITS:
        raise ValueError(f"E-M init must be one of {EM_INITS}, got {init!r}")
    if restarts < 1:
        raise ValueError(f"restarts must be >= 1, got {restarts}")
    if not np.all(np.isfinite(X)):
        raise ValueError("E-M data contain NaN or infinite values")
    gm = GaussianMixture(n_components=int(k), covariance_type="full", n_init=int(restarts), max_iter=max_iter,
                         tol=tol, reg_covar=reg_covar, init_params=init, random_state=int(seed) % (2 ** 32))
    with threadpool_limits(1):   # 6 x 6 matrices: BLAS threads only spin (on 2 busy cores 20x the CPU, 20x the wall)
        gm.fit(X)
        labels = gm.predict(X).astype(np.int64)
        ll = float(gm.score(X) * X.shape[0])
    return EmResult(labels=labels, means=gm.means_.copy(), covariances=gm.covariances_.copy(),
                    weights=gm.weights_.copy(), log_likelihood=ll,
                    restarts=int(restarts), seed=int(seed))
