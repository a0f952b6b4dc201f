"""Fiducial markers: ArUco (OpenCV ``DICT_4X4_50``) textures on the task objects, and their
detection and pose estimation in the head camera's images (the thesis tracked task objects with
AR tags, Ch. 5.4).

API::

    write_marker_textures(directory, ids=range(50))      # the PNG textures the simulator applies
    det = FiducialDetector(K, marker_sizes={id: side_m}, objects={id: (object_id, marker_in_object)})
    det = FiducialDetector.for_scene(scene, K)           # sizes and offsets from the scene
    for d in det.detect(rgb, camera_pose_in_torso):      # camera pose = optical frame in the torso frame
        d.object_id, d.marker_id, d.pose (7,) object pose in torso, d.reprojection_error (px)
        d.marker_pose (7,) marker pose in torso, d.corners (4, 2) px
        # a Detection also unpacks as (object_id, marker_id, pose_in_torso, reprojection_error)
    det.reset()                                          # forget the per-marker history (new scene)

Pipeline: grey image, 3x3 Gaussian blur (takes the simulated sensor noise out), ArUco detection
with AprilTag-style corner refinement (on these rendered images it is the only refinement without
a ~2 % depth bias), IPPE-square pose per marker, camera -> torso -> object. The textures carry a
half-cell white margin around the 6x6-cell black square; ``marker_sizes`` are the black squares.
A detector keeps a little history per marker, so use one per camera stream (not thread-safe).

A detected object's pose is the marker pose composed with the inverse of the marker's known
offset on the object. What detection gives, the detector passes on: pixel noise from rendering and
corner localisation, no detection when a marker is occluded (e.g. by the arm) or out of view, and
the planar-pose ambiguity of small, steeply viewed squares. Both IPPE solutions are computed; when
their reprojection errors are close (ratio below ``ambiguity_ratio``) the pose is ambiguous and the
detector keeps the solution whose object orientation is closer to the last pose it reported for
that marker, or, with no history yet, to the object standing upright in the torso frame (task
objects rest on the table); otherwise the lower-error solution. Markers whose chosen solution's
reprojection error exceeds ``max_reprojection_error`` px are dropped (the limit applies to the pose
that would be reported, not to the lower-error one). ``reset()`` forgets the history.

Partly hidden markers (an arm over a corner) are still decoded, with a corner moved by a few
pixels; a square of known size fits such a quad with a small residual by tilting and moving away
(measured: a corner 5 px off gives ~1 px mean error and a pose 60-100 mm deeper), or, with the
other IPPE solution winning by a ratio of 1.9-2.0, an orientation 112 deg off.
``DEFAULT_AMBIGUITY_RATIO`` (3) makes the second case a history decision; no single-image test
measured (``benchmarks/bench_fiducial_limit.py``) separates the remaining wrong ones (11-29 mm off,
<= 4 deg) from good detections in plain view: the largest corner's error, the rectified marker's
correlation with its texture (whole and per corner), the contrast across its edges, the quad's side
ratio, the IPPE ratio itself, and the jump from the marker's last reported pose all overlap.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Mapping

import cv2
import numpy as np

from lfd_data.geometry import matrix_to_quat, pose_compose, pose_inverse, quat_angle, quat_to_matrix

ARUCO_DICT_ID = cv2.aruco.DICT_4X4_50
BORDER_CELLS = 0.5      # white margin (cells) around the 6-cell black square in the texture
QUAD_SCALE = (6 + 2 * BORDER_CELLS) / 6   # textured square side / black square side


def aruco_dictionary():
    return cv2.aruco.getPredefinedDictionary(ARUCO_DICT_ID)


def marker_image(marker_id: int, cell_px: int = 32) -> np.ndarray:
    """Grey image of marker ``marker_id`` with a half-cell white margin ((6 + 1) * cell_px square)."""
    inner = cv2.aruco.generateImageMarker(aruco_dictionary(), int(marker_id), 6 * cell_px)
    b = int(round(BORDER_CELLS * cell_px))
    return cv2.copyMakeBorder(inner, b, b, b, b, cv2.BORDER_CONSTANT, value=255)


def write_marker_textures(directory: str | Path, ids: Iterable[int] = range(50), cell_px: int = 32) -> list[Path]:
    """Write ``aruco_4x4_50_<id>.png`` textures (RGB) into ``directory``."""
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    out = []
    for i in ids:
        p = d / f"aruco_4x4_50_{int(i):02d}.png"
        cv2.imwrite(str(p), cv2.cvtColor(marker_image(i, cell_px), cv2.COLOR_GRAY2BGR))
        out.append(p)
    return out


# The bridge's default limit on a detection's mean corner reprojection error (px), from
# benchmarks/bench_fiducial_limit.py (choose_reprojection_limit): 1.5 x the largest error of the
# good detections (pose within 1 cm / 5 deg of ground truth) of objects in plain view over a grid of
# poses across the workspace of both scenes, 0.46 px -> 0.69 px. It kept all 1183 good detections
# (plain view and during teacher demonstrations) and dropped 13 of the 24 bad ones (markers partly
# hidden by an arm, 11-99 mm off; the 11 kept were off by up to 62 mm and 112 deg); with
# DEFAULT_AMBIGUITY_RATIO 3 (was 1.6) it drops 15 and keeps 9, off by 11-29 mm and <= 4 deg, still
# all 1183 good ones. The earlier 0.3 px dropped valid detections in plain view (0.33-0.46 px around
# the red block at (0.63, 0.23), yaw 15 deg).
DEFAULT_MAX_REPROJECTION_ERROR = 0.7

# IPPE's two solutions for one square: below this ratio of their reprojection errors the pose is
# ambiguous and the marker's history (or, with none, the upright prior) decides. Measured with
# benchmarks/bench_fiducial_limit.py (1207 detections): at 1.6 two detections of the partly hidden
# whiteboard marker holder were reported 112 deg / 60 mm off (the wrong solution won by a ratio of
# 1.88 and 1.97); every ratio from 2 to 6 gives the same result (those two dropped, all 1183 good
# detections kept), 3 lies inside that range with a margin on both sides.
DEFAULT_AMBIGUITY_RATIO = 3.0


@dataclass
class Detection:
    object_id: str
    marker_id: int
    pose: np.ndarray                # object pose in the torso frame
    reprojection_error: float       # mean corner error, pixels
    marker_pose: np.ndarray         # marker pose in the torso frame
    corners: np.ndarray             # (4, 2) image corners

    def __iter__(self):
        return iter((self.object_id, self.marker_id, self.pose, self.reprojection_error))


def _rodrigues_pose(rvec, tvec) -> np.ndarray:
    R, _ = cv2.Rodrigues(np.asarray(rvec, float).reshape(3, 1))
    return np.concatenate([np.asarray(tvec, float).reshape(3), matrix_to_quat(R)])


class FiducialDetector:
    """ArUco detection and per-marker pose estimation (IPPE square) in the torso frame."""

    def __init__(self, K, marker_sizes: Mapping[int, float],
                 objects: Mapping[int, tuple[str, np.ndarray]] | None = None, dist_coeffs=None,
                 max_reprojection_error: float = 2.0, ambiguity_ratio: float = DEFAULT_AMBIGUITY_RATIO, blur_ksize: int = 3):
        self.K = np.asarray(K, float)
        if self.K.shape != (3, 3):
            raise ValueError(f"K must be 3x3, got {self.K.shape}")
        self.marker_sizes = {int(k): float(v) for k, v in marker_sizes.items()}
        self.objects = {int(k): (str(v[0]), np.asarray(v[1], float)) for k, v in (objects or {}).items()}
        self.dist = np.zeros(5) if dist_coeffs is None else np.asarray(dist_coeffs, float)
        self.max_reprojection_error = float(max_reprojection_error)
        self.ambiguity_ratio = float(ambiguity_ratio)
        self.blur_ksize = int(blur_ksize)
        self._last: dict[int, np.ndarray] = {}
        params = cv2.aruco.DetectorParameters()
        # AprilTag-style edge refinement: on the rendered (aliased) images it removes the ~2 %
        # scale (depth) bias that sub-pixel corner refinement leaves (measured: mean depth error
        # 19 mm -> 0.3 mm at 0.8 m). A 3x3 Gaussian blur first (blur_ksize) takes the sensor noise
        # out, which otherwise makes the refinement ~10x slower (90 -> 10 ms per frame).
        params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_APRILTAG
        self._detector = cv2.aruco.ArucoDetector(aruco_dictionary(), params)

    @classmethod
    def for_scene(cls, scene, K, **kw) -> "FiducialDetector":
        objs = scene.marker_objects
        return cls(K, scene.marker_sizes, {mid: (o.id, o.marker.offset) for mid, o in objs.items()}, **kw)

    def detect_markers(self, rgb: np.ndarray):
        """(corners list of (4, 2), ids) of the known markers found in the image."""
        img = np.asarray(rgb)
        if img.ndim == 3:
            img = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY)
        if img.dtype != np.uint8 or img.ndim != 2:
            raise ValueError(f"expected an 8-bit RGB or grey image, got {rgb.dtype} {rgb.shape}")
        if self.blur_ksize > 1:
            img = cv2.GaussianBlur(img, (self.blur_ksize, self.blur_ksize), 0)
        corners, ids, _ = self._detector.detectMarkers(img)
        if ids is None:
            return [], []
        out_c, out_i = [], []
        for c, i in zip(corners, ids.reshape(-1)):
            if int(i) in self.marker_sizes:
                out_c.append(np.asarray(c, float).reshape(4, 2))
                out_i.append(int(i))
        return out_c, out_i

    def reset(self) -> None:
        """Forget the last reported poses (used to resolve ambiguous detections)."""
        self._last.clear()

    def marker_pose_candidates(self, corners: np.ndarray, size: float) -> list[tuple[np.ndarray, float]]:
        """The IPPE solutions [(marker pose (7,) in the optical frame, mean reprojection error px)],
        best first."""
        h = size / 2.0
        obj = np.array([[-h, h, 0], [h, h, 0], [h, -h, 0], [-h, -h, 0]], float)
        img = np.asarray(corners, float).reshape(4, 1, 2)
        n, rvecs, tvecs, _ = cv2.solvePnPGeneric(obj, img, self.K, self.dist, flags=cv2.SOLVEPNP_IPPE_SQUARE)
        out = []
        for rvec, tvec in zip(rvecs[:n], tvecs[:n]):
            proj, _ = cv2.projectPoints(obj, rvec, tvec, self.K, self.dist)
            err = float(np.mean(np.linalg.norm(proj.reshape(4, 2) - img.reshape(4, 2), axis=1)))
            out.append((_rodrigues_pose(rvec, tvec), err))
        return sorted(out, key=lambda c: c[1])

    def marker_pose_in_camera(self, corners: np.ndarray, size: float):
        """(pose (7,) of the marker in the optical frame, mean reprojection error px), lowest error."""
        cands = self.marker_pose_candidates(corners, size)
        return cands[0] if cands else (None, np.inf)

    def detect(self, rgb: np.ndarray, camera_pose_in_torso, rejected: list | None = None) -> list[Detection]:
        """Object poses (torso frame) for every known marker visible in ``rgb``.

        Markers whose chosen pose's reprojection error exceeds ``max_reprojection_error`` are not
        returned; with a ``rejected`` list they are appended to it (as Detections, their error
        included), so that a caller can say an object was seen and why it was dropped.
        """
        out = []
        for corners, mid in zip(*self.detect_markers(rgb)):
            d, accepted = self.estimate(corners, mid, camera_pose_in_torso)
            if accepted:
                out.append(d)
            elif rejected is not None and d is not None:
                rejected.append(d)
        return out

    def estimate(self, corners: np.ndarray, marker_id: int, camera_pose_in_torso) -> tuple[Detection | None, bool]:
        """(Detection, accepted) for one marker's image corners (4, 2): the IPPE solution chosen
        as the module docstring says; accepted when its reprojection error is within
        ``max_reprojection_error`` (then it becomes the marker's history). (None, False): no pose."""
        cam = np.asarray(camera_pose_in_torso, float)
        mid = int(marker_id)
        cands = self.marker_pose_candidates(corners, self.marker_sizes[mid])
        if not cands or not np.isfinite(cands[0][1]):
            return None, False
        oid, offset = self.objects.get(mid, (f"marker_{mid}", np.array([0, 0, 0, 0, 0, 0, 1.0])))
        poses = [(pose_compose(pose_compose(cam, pc), pose_inverse(offset)), pose_compose(cam, pc), e)
                 for pc, e in cands]
        choice = poses[0]
        if len(poses) > 1 and poses[1][2] < self.ambiguity_ratio * max(poses[0][2], 1e-3):
            if mid in self._last:
                ref = self._last[mid][3:]
                choice = min(poses[:2], key=lambda p: quat_angle(p[0][3:], ref))
            else:       # upright: the object's z axis closest to the torso's
                choice = max(poses[:2], key=lambda p: quat_to_matrix(p[0][3:])[2, 2])
        obj_t, marker_t, err = choice
        d = Detection(oid, mid, obj_t, err, marker_t, np.asarray(corners, float))
        if not err <= self.max_reprojection_error:
            return d, False
        self._last[mid] = obj_t
        return d, True


def choose_reprojection_limit(reprojection_errors, position_errors, angle_errors_deg, plain_view,
                              position_tolerance: float = 0.010, angle_tolerance_deg: float = 5.0,
                              margin: float = 1.5) -> float:
    """The reprojection-error limit (px) from detections measured against ground truth.

    A valid object in plain view must never be discarded: the limit is ``margin`` times the
    largest reprojection error of the good detections (pose within ``position_tolerance`` m and
    ``angle_tolerance_deg``) of objects in plain view (``plain_view`` True: the static grid over
    the workspace). Detections of markers partly hidden by an arm have errors from below that up
    to several pixels, so the limit drops those above it and no limit could drop them all without
    discarding objects in plain view (``benchmarks/bench_fiducial_limit.py`` prints both).
    """
    err = np.asarray(reprojection_errors, float)
    good = ((np.asarray(position_errors, float) <= position_tolerance)
            & (np.asarray(angle_errors_deg, float) <= angle_tolerance_deg))
    ref = err[good & np.asarray(plain_view, bool)]
    if not len(ref):
        raise ValueError("choose_reprojection_limit: no good detection of an object in plain view")
    return float(margin * ref.max())
