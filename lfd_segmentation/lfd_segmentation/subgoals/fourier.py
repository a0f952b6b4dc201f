"""Fourier basis for linear value-function approximation (Konidaris, Osentoski and Thomas 2011),
as used by the Light-Chain agents (thesis Sec. 3.5.2).

A state ``s`` scaled to ``[0, 1]^d`` has features ``phi_i(s) = cos(pi c_i . s)`` for integer
coefficient vectors ``c_i``:

- the *full* order-n basis takes every ``c in {0..n}^d`` ((n + 1)^d features; the top-level
  policy's third-order basis over the 4-D problem-space: 256 features);
- the *decoupled* order-n basis varies one coordinate at a time: the constant plus
  ``cos(pi c s_j)`` for ``c = 1..n`` and every ``j`` (1 + n d features; the options' fifth-order
  basis over the 6-D agent-space: 31 features).

Gradient steps are scaled per feature by ``1 / ||c_i||`` (1 for the constant), as Konidaris et al.
recommend.
"""
from __future__ import annotations

import itertools
import math

import numpy as np
from numba import njit


def full_coefficients(order: int, dims: int) -> np.ndarray:
    """All ``c in {0..order}^dims``, shape ((order+1)^dims, dims)."""
    if order < 0 or dims < 1:
        raise ValueError(f"need order >= 0 and dims >= 1 (got {order}, {dims})")
    return np.array(list(itertools.product(range(order + 1), repeat=dims)), dtype=np.float64)


def decoupled_coefficients(order: int, dims: int) -> np.ndarray:
    """The constant and ``c e_j`` for ``c = 1..order``, ``j = 0..dims-1``: shape (1 + order*dims, dims)."""
    if order < 0 or dims < 1:
        raise ValueError(f"need order >= 0 and dims >= 1 (got {order}, {dims})")
    rows = [np.zeros(dims)]
    for j in range(dims):
        for c in range(1, order + 1):
            r = np.zeros(dims)
            r[j] = c
            rows.append(r)
    return np.array(rows, dtype=np.float64)


def learning_rate_scaling(coefficients: np.ndarray) -> np.ndarray:
    """Per-feature step-size factors ``1 / ||c_i||`` (1 where ``c_i = 0``)."""
    norms = np.linalg.norm(np.asarray(coefficients, float), axis=1)
    return np.where(norms > 0, 1.0 / np.where(norms > 0, norms, 1.0), 1.0)


@njit(cache=True)
def features(C, s, out):
    """``out[i] = cos(pi * C[i] . s)`` (s already scaled to [0, 1])."""
    F, d = C.shape
    for i in range(F):
        t = 0.0
        for j in range(d):
            c = C[i, j]
            if c != 0.0:
                t += c * s[j]
        out[i] = math.cos(math.pi * t)


def features_np(C: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Plain NumPy version of :func:`features` (rows of s are states)."""
    return np.cos(np.pi * np.asarray(s, float) @ np.asarray(C, float).T)


@njit(cache=True)
def features_xy_flags(order, s, out):
    """The full order-n basis over ``(x, y, b1, b2)`` with boolean ``b1, b2`` (the Light-Chain
    problem-space), in the row order of ``full_coefficients(order, 4)``. Equal to :func:`features`
    but with (n+1)^2 cosines instead of (n+1)^4: for integer c, ``cos(t + pi c b) = (-1)^(c b) cos t``."""
    m = order + 1
    b1 = s[2] > 0.5
    b2 = s[3] > 0.5
    i = 0
    for c1 in range(m):
        for c2 in range(m):
            base = math.cos(math.pi * (c1 * s[0] + c2 * s[1]))
            for c3 in range(m):
                for c4 in range(m):
                    odd = ((c3 if b1 else 0) + (c4 if b2 else 0)) % 2
                    out[i] = -base if odd == 1 else base
                    i += 1
