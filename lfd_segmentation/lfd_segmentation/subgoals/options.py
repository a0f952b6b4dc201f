"""From clusters to option termination sets (thesis Sec. 3.4.1, the mapping M of Algorithm 3).

Cluster i with mean ``mu_i`` and covariance ``Sigma_i`` gives the termination set
``T_i(x) = 1  iff  sqrt((x - mu_i)^T Sigma_i^{-1} (x - mu_i)) <= eps_i``, where ``eps_i`` is the
largest Mahalanobis distance of any subgoal sample assigned to cluster i (so every one of its
samples lies inside). A set is stored as ``(mean, precision matrix, radius)``; the hand-coded
"perfect" sets of the Light-Chain experiment (within 1 unit of a given light, Sec. 3.5.2) are the
same form with a rank-2 precision.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit


@dataclass(frozen=True)
class TerminationSets:
    means: np.ndarray       # (K, d)
    precisions: np.ndarray  # (K, d, d)
    radii: np.ndarray       # (K,)
    source: str = ""

    @property
    def count(self) -> int:
        return int(self.means.shape[0])

    def distances(self, X: np.ndarray) -> np.ndarray:
        """Mahalanobis distance of every row of X to every set's mean: (n, K)."""
        X = np.atleast_2d(np.asarray(X, float))
        D = X[:, None, :] - self.means[None, :, :]
        q = np.einsum("nka,kab,nkb->nk", D, self.precisions, D)
        return np.sqrt(np.maximum(q, 0.0))

    def contains(self, X: np.ndarray) -> np.ndarray:
        """(n, K) booleans: which termination sets hold each row of X."""
        return self.distances(X) <= self.radii[None, :]


def termination_sets_from_clusters(X: np.ndarray, labels: np.ndarray, means: np.ndarray, covariances: np.ndarray,
                                   source: str = "") -> TerminationSets:
    """Algorithm 3 step 3: one Mahalanobis ball per cluster, radius = its farthest own sample."""
    X = np.asarray(X, float)
    labels = np.asarray(labels)
    means = np.asarray(means, float)
    covariances = np.asarray(covariances, float)
    K = means.shape[0]
    if labels.shape[0] != X.shape[0]:
        raise ValueError(f"{labels.shape[0]} labels for {X.shape[0]} samples")
    prec = np.linalg.inv(covariances)
    prec = 0.5 * (prec + np.swapaxes(prec, 1, 2))
    radii = np.zeros(K)
    for k in range(K):
        Xk = X[labels == k]
        if Xk.shape[0] == 0:
            continue
        D = Xk - means[k]
        radii[k] = float(np.sqrt(np.max(np.einsum("na,ab,nb->n", D, prec[k], D))))
    return TerminationSets(means=means.copy(), precisions=prec, radii=radii, source=source)


def hand_coded_light_chain() -> TerminationSets:
    """The perfect Light-Chain options: terminate within 1 unit of the red / green / blue light."""
    means = np.zeros((3, 6))
    prec = np.zeros((3, 6, 6))
    for c in range(3):
        prec[c, c, c] = 1.0
        prec[c, 3 + c, 3 + c] = 1.0
    return TerminationSets(means=means, precisions=prec, radii=np.ones(3), source="hand-coded")


@njit(cache=True)
def in_set(k, x, means, precisions, radii):
    d = x.shape[0]
    q = 0.0
    for a in range(d):
        da = x[a] - means[k, a]
        if da == 0.0:
            continue
        for b in range(d):
            q += da * precisions[k, a, b] * (x[b] - means[k, b])
    return q <= radii[k] * radii[k]
