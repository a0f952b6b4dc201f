"""From clusters to option termination sets (thesis Sec. 3.4.1, the mapping M of Algorithm 3).

Cluster i with mean ``mu_i`` and covariance ``Sigma_i`` gives the termination set
``T_i(x) = 1  iff  sqrt((x - mu_i)^T Sigma_i^{-1} (x - mu_i)) <= eps_i``, where ``eps_i`` is the
largest Mahalanobis distance of any subgoal sample assigned to cluster i (so every one of its
samples lies inside). A set is stored as ``(mean, precision matrix, radius)``; the hand-coded
"perfect" sets of the Light-Chain experiment (within 1 unit of a given light, Sec. 3.5.2) are the
same form with a rank-2 precision.

Which clusters become options (``option_sets_from_clusters``; not in the thesis, which maps every
cluster, a stated deviation): a cluster is *not* made an option when

- it is **degenerate**: fewer than ``d + 1`` samples. Its own samples then span fewer than d
  dimensions, so its covariance in the others is the prior's and its radius the farthest of at
  most d points: its ball is not defined by its own data, as the mapping M presupposes.
- it is **redundant**: every one of its samples already lies in the termination set of another
  option (checked from the smallest cluster up, against the options still kept). It adds no
  recall (Sec. 3.3) and breaks minimality. On the Light-Chain subgoals the IGMM's extra clusters
  are of this kind: a tight cluster at the centre of all six dimensions (samples from tasks whose
  three lights are all close together, e.g. 47 red and 36 blue samples), which the Gaussian
  mixture adds because the other lights' distances are peaked, not Gaussian, and single
  outlying samples. The first mixes two latent options, the case Sec. 3.3 calls unreliable
  (separability), and as options both only cost exploration.

A true cluster is never covered so: each light's cluster has 15-20 % of its samples in the other
options' sets, the extra ones 100 %. The kept sets are those ``termination_sets_from_clusters``
gives the kept clusters (unchanged radii).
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


@dataclass(frozen=True)
class OptionSelection:
    """The clusters made options and why the others were not (cluster indices as in ``labels``)."""
    sets: TerminationSets         # one set per kept cluster, in the order of ``kept``
    kept: tuple
    degenerate: tuple             # fewer than min_points samples
    redundant: tuple              # every sample inside the kept options' sets
    sizes: tuple                  # samples per cluster


def option_sets_from_clusters(X: np.ndarray, labels: np.ndarray, means: np.ndarray, covariances: np.ndarray,
                              source: str = "", min_points: int | None = None) -> OptionSelection:
    """Algorithm 3 steps 2-3 with the rule above: the termination sets of the clusters that are
    neither degenerate (fewer than ``min_points`` samples, default d + 1) nor redundant (all their
    samples inside the other kept options' sets). If no cluster has ``min_points`` samples, the
    largest one is kept (a library needs an option)."""
    X = np.asarray(X, float)
    labels = np.asarray(labels)
    full = termination_sets_from_clusters(X, labels, means, covariances, source)
    K = full.count
    d = X.shape[1]
    need = d + 1 if min_points is None else int(min_points)
    sizes = np.bincount(labels, minlength=K)[:K]
    degenerate = [k for k in range(K) if sizes[k] < need]
    keep = [k for k in range(K) if sizes[k] >= need] or [int(np.argmax(sizes))]
    degenerate = [k for k in degenerate if k not in keep]
    inside = full.contains(X)
    redundant = []
    for k in sorted(keep, key=lambda j: (sizes[j], -j)):   # smallest first, so a large cluster outlives a small one
        others = [j for j in keep if j != k and j not in redundant]
        if others and bool(inside[labels == k][:, others].any(axis=1).all()):
            redundant.append(k)
    kept = [k for k in keep if k not in redundant]
    idx = np.array(kept, int)
    sets = TerminationSets(means=full.means[idx].copy(), precisions=full.precisions[idx].copy(),
                           radii=full.radii[idx].copy(), source=source)
    return OptionSelection(sets=sets, kept=tuple(kept), degenerate=tuple(degenerate),
                           redundant=tuple(sorted(redundant)), sizes=tuple(int(n) for n in sizes))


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
