"""Preprocessing and VAR design matrices (thesis Ch. 4.4.2; toolbox ``test_Scott_Niekum.m``).

Each dimension is (optionally) smoothed with a moving average, shifted to zero mean and scaled
so that its first differences have unit variance, over all sequences of one model together.
The shift and scale are kept (:class:`Preprocessing`) so that learned VAR parameters can be
mapped back to raw units and a skill library can preprocess new data exactly as its own.

A sequence may consist of several chunks (an arm's active runs in one demonstration); the VAR
history never crosses a chunk boundary, so each chunk loses its first r steps as observations
(those steps get the label of step r).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lfd_data import SEGMENTATION_MIN_STEPS, DataError


@dataclass
class Preprocessing:
    mean: np.ndarray    # (D,) subtracted
    scale: np.ndarray   # (D,) divided by (std of the first differences, floored)
    keep: np.ndarray | None = None  # (D,) bool: dimensions modelled (exactly constant ones are dropped)

    def __post_init__(self) -> None:
        self.mean = np.asarray(self.mean, float)
        self.scale = np.asarray(self.scale, float)
        self.keep = np.ones(len(self.mean), bool) if self.keep is None else np.asarray(self.keep, bool)

    def apply(self, y: np.ndarray) -> np.ndarray:
        return ((np.asarray(y, float) - self.mean) / self.scale)[:, self.keep]

    def to_dict(self) -> dict:
        return {"mean": self.mean.tolist(), "scale": self.scale.tolist(), "keep": self.keep.tolist()}

    @classmethod
    def from_dict(cls, d: dict) -> "Preprocessing":
        return cls(np.asarray(d["mean"], float), np.asarray(d["scale"], float), d.get("keep"))


def smooth(y: np.ndarray, radius: int) -> np.ndarray:
    """Centred moving average of radius ``radius``, shrinking at the ends (as in the toolbox)."""
    if radius <= 0 or len(y) < 2:
        return np.asarray(y, float)
    y = np.asarray(y, float)
    T = len(y)
    c = np.vstack([np.zeros((1, y.shape[1])), np.cumsum(y, axis=0)])
    lo = np.maximum(np.arange(T) - radius, 0)
    hi = np.minimum(np.arange(T) + radius, T - 1) + 1
    return (c[hi] - c[lo]) / (hi - lo)[:, None]


def check_sequences(chunks_per_seq: list[list[np.ndarray]], names: list[str],
                    min_steps: int = SEGMENTATION_MIN_STEPS) -> int:
    """Validate raw data: finite, 2-D, equal dimensions, long enough. Returns d."""
    if not chunks_per_seq:
        raise DataError("no sequences to segment")
    d = None
    for chunks, name in zip(chunks_per_seq, names):
        total = 0
        for c in chunks:
            c = np.asarray(c)
            if c.ndim != 2:
                raise DataError(f"{name}: expected a T x D array, got shape {c.shape}")
            if c.dtype.kind not in "fiu":
                raise DataError(f"{name}: data must be numeric (dtype {c.dtype})")
            if d is None:
                d = c.shape[1]
            if c.shape[1] != d:
                raise DataError(f"{name}: has {c.shape[1]} dimensions, the others have {d}")
            if not np.all(np.isfinite(c)):
                t = int(np.argwhere(~np.isfinite(c))[0][0])
                raise DataError(f"{name}: contains NaN or inf (first at step {t})")
            total += c.shape[0]
        if total < min_steps:
            raise DataError(f"{name}: has {total} steps; at least {min_steps} are needed")
    if not d:
        raise DataError("sequences have no dimensions")
    return d


def fit_preprocessing(chunks: list[np.ndarray], min_diff_std: float) -> Preprocessing:
    """Zero mean and unit-variance first differences per dimension (std floored at ``min_diff_std``).

    A dimension whose value never changes (first differences all zero, e.g. a fixed orientation
    in simulation) is dropped: under the MNIW model its residual is exactly zero, so its noise
    variance shrinks like 1/n and the likelihood grows without bound with the number of steps a
    mode owns, which biases the sampler towards merging everything.
    """
    allc = np.vstack(chunks)
    mean = allc.mean(axis=0)
    diffs = [np.diff(c, axis=0) for c in chunks if len(c) > 1]
    dif = np.vstack(diffs) if diffs else np.zeros((1, allc.shape[1]))
    std = dif.std(axis=0, ddof=1) if len(dif) > 1 else np.zeros(allc.shape[1])
    keep = np.max(np.abs(dif), axis=0) > 1e-12 * np.maximum(1.0, np.abs(mean))
    if not np.any(keep):
        raise DataError("every dimension is constant over all the data: nothing to segment")
    return Preprocessing(mean, np.maximum(std, min_diff_std), keep)


@dataclass
class SequenceData:
    """One BP-AR-HMM object (a sequence of one or more chunks) in VAR design form."""

    Zxy: np.ndarray        # (n, m + d): [x_t, y_t] of every modelled step
    starts: np.ndarray     # (c,) first modelled step of each chunk (within this sequence)
    step_index: list       # per chunk: the original step indices (length L) of that chunk
    modelled_from: int     # r: the first r steps of each chunk are history only

    @property
    def length(self) -> int:
        return self.Zxy.shape[0]


def design(chunks: list[np.ndarray], r: int, affine: bool, step_index: list | None = None) -> SequenceData:
    """Stack ``x_t = [y_{t-1}, ..., y_{t-r}, (1)]`` and ``y_t`` for every chunk of a sequence."""
    rows, starts, idx = [], [], []
    n = 0
    for ci, c in enumerate(chunks):
        c = np.asarray(c, float)
        L = len(c)
        idx.append(np.arange(L) if step_index is None else np.asarray(step_index[ci]))
        if L <= r:
            continue
        lags = [c[r - j - 1:L - j - 1] for j in range(r)]
        X = np.hstack(lags + ([np.ones((L - r, 1))] if affine else []))
        rows.append(np.hstack([X, c[r:]]))
        starts.append(n)
        n += L - r
    if not rows:
        raise DataError("a sequence has no chunk longer than the AR order")
    return SequenceData(np.ascontiguousarray(np.vstack(rows)), np.asarray(starts, np.int64), idx, r)


def labels_for_chunks(seq: SequenceData, z: np.ndarray) -> list[np.ndarray]:
    """Per chunk, one label per original step: the first r steps get the label of step r.

    Chunks too short to model get the label of the nearest modelled chunk (or -1 if none).
    """
    r = seq.modelled_from
    out, pos = [], 0
    for idx in seq.step_index:
        L = len(idx)
        if L <= r:
            out.append(None)
            continue
        zz = z[pos:pos + L - r]
        pos += L - r
        out.append(np.concatenate([np.full(r, zz[0]), zz]).astype(np.int64))
    for i, o in enumerate(out):
        if o is None:
            near = [j for j in range(len(out)) if out[j] is not None]
            lab = -1
            if near:
                j = min(near, key=lambda j: abs(j - i))
                lab = int(out[j][0] if j > i else out[j][-1])
            out[i] = np.full(len(seq.step_index[i]), lab, np.int64)
    return out
