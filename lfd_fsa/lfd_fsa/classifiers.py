"""Transition classifiers and nearest-neighbour exemplar choice (thesis Ch. 5.3.2-5.3.3).

Features are ``lfd_data.Observation.feature_vector(object_ids)``: left pose, right pose (x, y, z,
qx, qy, qz, qw with w >= 0), left and right gripper, then each task object's pose; this is
``y in SE(3)_1 x ... x SE(3)_{n+2} x R^2`` of the thesis.

Feature scaling (:class:`FeatureScaler`): per-dimension standardisation over the classifier's own
training set, ``(x - mean) / max(std, floor)``, with a floor per kind of dimension: 2 cm for
positions, 0.05 for quaternion components (about 6 degrees of rotation), 1 cm for gripper
openings. The floor sets how much a difference matters where the training data barely vary: a
dimension that is constant up to sensor noise (the robot's home pose at START, an object that
has not moved yet) then weighs (noise / floor)^2, next to nothing, instead of being blown up to
unit variance. So in pick-and-place the START classifier and the exemplar choice pick by the
object configuration, which is what varies between demonstrations, while the robot's (almost
identical) home pose does not decide; and after standardisation a position and an orientation
dimension that vary over the training set count alike, metres and quaternion units no longer matter.

Any multi-class classifier with ``fit(X, labels) -> self`` and ``predict(X) -> labels`` (the
scikit-learn convention) can stand in for the default :class:`NearestNeighborClassifier`: give
a ``classifier_factory`` to :func:`lfd_fsa.make_sequencer`.
"""
from __future__ import annotations

from typing import Callable, Protocol, Sequence

import numpy as np

from lfd_data.model import DataError

POSITION_FLOOR = 0.02      # m
ORIENTATION_FLOOR = 0.05   # quaternion component
GRIPPER_FLOOR = 0.01       # m
ROBOT_FEATURES = 16        # two poses (7 each) and two grippers


def feature_floors(dim: int, position: float = POSITION_FLOOR, orientation: float = ORIENTATION_FLOOR,
                   gripper: float = GRIPPER_FLOOR) -> np.ndarray:
    """Scale floors for a feature vector of length ``dim`` = 16 + 7 n (n task objects)."""
    if dim < ROBOT_FEATURES or (dim - ROBOT_FEATURES) % 7:
        raise DataError(f"a feature vector has {dim} numbers; expected 16 + 7 per task object")
    pose = [position] * 3 + [orientation] * 4
    floors = pose + pose + [gripper, gripper] + pose * ((dim - ROBOT_FEATURES) // 7)
    return np.asarray(floors, float)


class FeatureScaler:
    """Per-dimension standardisation with a floor on the scale (see the module docstring)."""

    def __init__(self, floors: np.ndarray | None = None) -> None:
        self.floors = None if floors is None else np.asarray(floors, float)
        self.mean: np.ndarray | None = None
        self.scale: np.ndarray | None = None

    def fit(self, X: np.ndarray) -> "FeatureScaler":
        X = _matrix(X)
        floors = self.floors if self.floors is not None else feature_floors(X.shape[1])
        if floors.shape != (X.shape[1],):
            raise DataError(f"{len(floors)} scale floors for {X.shape[1]} features")
        self.mean = X.mean(axis=0)
        self.scale = np.maximum(X.std(axis=0), floors)
        return self

    def transform(self, X: np.ndarray) -> np.ndarray:
        if self.mean is None:
            raise RuntimeError("FeatureScaler.transform before fit")
        X = _matrix(X)
        if X.shape[1] != self.mean.shape[0]:
            raise DataError(f"an observation has {X.shape[1]} features; the classifier was trained on {self.mean.shape[0]}")
        return (X - self.mean) / self.scale


class Classifier(Protocol):
    """Any multi-class classifier: ``fit(X (n, d), labels (n,)) -> self``, ``predict(X (m, d)) -> (m,) labels``."""

    def fit(self, X: np.ndarray, labels: Sequence[str]) -> "Classifier": ...

    def predict(self, X: np.ndarray) -> Sequence[str]: ...


class NearestNeighborClassifier:
    """1-nearest neighbour in scaled feature space; ties go to the earliest training example."""

    def __init__(self, scaler: FeatureScaler | None = None) -> None:
        self.scaler = scaler if scaler is not None else FeatureScaler()
        self._X: np.ndarray | None = None
        self.labels: list[str] = []

    def fit(self, X: np.ndarray, labels: Sequence[str], scale_with: np.ndarray | None = None) -> "NearestNeighborClassifier":
        """Keep the training examples ``X`` (scaled) and their labels; the scaling is fitted to
        ``scale_with`` (feature vectors) when given, else to ``X``."""
        X = _matrix(X)
        if len(labels) != X.shape[0]:
            raise DataError(f"{len(labels)} labels for {X.shape[0]} training examples")
        if X.shape[0] == 0:
            raise DataError("a classifier needs at least one training example")
        self._X = self.scaler.fit(X if scale_with is None else _matrix(scale_with)).transform(X)
        self.labels = [str(x) for x in labels]
        return self

    def kneighbor(self, x: np.ndarray) -> tuple[int, float]:
        """(index of the nearest training example, its scaled Euclidean distance) for one feature vector."""
        if self._X is None:
            raise RuntimeError("NearestNeighborClassifier used before fit")
        z = self.scaler.transform(np.asarray(x, float).reshape(1, -1))[0]
        d = np.sqrt(np.sum((self._X - z) ** 2, axis=1))
        i = int(np.argmin(d))
        return i, float(d[i])

    def predict(self, X: np.ndarray) -> list[str]:
        return [self.labels[self.kneighbor(x)[0]] for x in _matrix(X)]


ClassifierFactory = Callable[[], Classifier]


def default_classifier_factory() -> Classifier:
    return NearestNeighborClassifier()


def _matrix(X) -> np.ndarray:
    X = np.asarray(X, float)
    if X.ndim == 1:
        X = X.reshape(1, -1)
    if X.ndim != 2:
        raise DataError(f"features must be a (n, d) matrix, got shape {X.shape}")
    if not np.all(np.isfinite(X)):
        raise DataError("an observation holds NaN or inf")
    return X
