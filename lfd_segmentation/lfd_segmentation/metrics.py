"""Normalised Hamming distance after the optimal one-to-one matching of labels (as in
NPBayesHMM's ``calcHammingDistance.m``; the matching by the Hungarian algorithm)."""
from __future__ import annotations

import numpy as np


def hamming_distance(truth, estimate, match: bool = True) -> float:
    """Fraction of steps whose label differs from the truth, after mapping estimated labels to
    true labels one-to-one so that agreement is largest (``match=False``: compare as they are)."""
    t = np.concatenate([np.asarray(x).ravel() for x in truth]) if isinstance(truth, (list, tuple)) else np.asarray(truth).ravel()
    e = np.concatenate([np.asarray(x).ravel() for x in estimate]) if isinstance(estimate, (list, tuple)) else np.asarray(estimate).ravel()
    if t.shape != e.shape:
        raise ValueError(f"label sequences differ in length ({t.size} vs {e.size})")
    if t.size == 0:
        return 0.0
    if not match:
        return float(np.mean(t != e))
    from scipy.optimize import linear_sum_assignment
    ut, ti = np.unique(t, return_inverse=True)
    ue, ei = np.unique(e, return_inverse=True)
    C = np.zeros((len(ut), len(ue)))
    np.add.at(C, (ti, ei), 1.0)
    r, c = linear_sum_assignment(-C)
    return float(1.0 - C[r, c].sum() / t.size)


def label_mapping(truth, estimate) -> dict:
    """The optimal estimate-label -> truth-label matching used by :func:`hamming_distance`."""
    from scipy.optimize import linear_sum_assignment
    t = np.concatenate([np.asarray(x).ravel() for x in truth])
    e = np.concatenate([np.asarray(x).ravel() for x in estimate])
    ut, ti = np.unique(t, return_inverse=True)
    ue, ei = np.unique(e, return_inverse=True)
    C = np.zeros((len(ut), len(ue)))
    np.add.at(C, (ti, ei), 1.0)
    r, c = linear_sum_assignment(-C)
    return {int(ue[j]): int(ut[i]) for i, j in zip(r, c)}
