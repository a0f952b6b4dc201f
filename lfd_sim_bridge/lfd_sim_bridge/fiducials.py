"""Fiducial markers: ArUco (OpenCV ``DICT_4X4_50``) textures on the task objects, and their
detection and pose estimation in the head camera's images (the thesis tracked task objects with
AR tags, Ch. 5.4).

API::

    write_marker_textures(directory, ids=range(50))      # the PNG textures the simulator applies
    det = FiducialDetector(K, marker_sizes={id: side_m}, objects={id: (object_id, marker_in_object)})
    det = FiducialDetector.for_scene(scene, K)           # sizes, offsets, supports and rest_up from the scene
    for d in det.detect(rgb, camera_pose_in_torso, torso_in_world=torso_pose):   # camera pose = optical frame in torso
        d.object_id, d.marker_id, d.pose (7,) object pose in torso, d.reprojection_error (px)
        d.marker_pose (7,) marker pose in torso, d.corners (4, 2) px, d.support_correction (m)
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
that marker, or, with no history yet, to the object resting as the scene places it: the solution
whose object axis that points up at the scene's pose (``rest_up``; the object's z for an upright
block) points most nearly up in the torso frame (task objects rest on the table); otherwise the
lower-error solution. The table-assembly leg lies on its side (its z, the leg's axis, horizontal):
with its z as the prior (as for every object before), the fresh detector took the wrong solution of
its 3 cm marker whenever the two were close, the leg tipped up (measured,
``bench_fiducial_limit.py --table``: 50 of the 257 leg detections of the static grid, 31 of the 41
of the "far away" group, 40-109 mm and 79-108 deg off, reprojection errors of 0.1-0.3 px, inside
the limit), and the history would then have kept it; with ``rest_up`` none. Markers whose chosen solution's
reprojection error exceeds ``max_reprojection_error`` px are dropped (the limit applies to the pose
that would be reported, not to the lower-error one). ``reset()`` forgets the history.

Partly hidden markers (an arm over a corner) are still decoded, with a corner moved by a few
pixels; a square of known size fits such a quad with a small residual by tilting and moving away
(measured: a corner 5 px off gives ~1 px mean error and a pose 60-100 mm deeper), or, with the
other IPPE solution winning by a ratio of 1.9-2.0, an orientation 112 deg off.
``DEFAULT_AMBIGUITY_RATIO`` (3) makes the second case a history decision.

Support constraint (the object's known geometry and the table plane): a small marker seen
obliquely gives its direction from the camera precisely and its distance poorly. Every wrong
detection the reprojection limit and the ambiguity ratio let through (9 of the 24 of
``benchmarks/bench_fiducial_limit.py``: 11-29 mm off, <= 4 deg; two of them in plain view, the
small marker on the holder's front face at the far end of the grid, seven partly hidden by an arm)
was off along the viewing ray, away from the camera, which put the object 8-23 mm *into* the surface
it stands on; a good detection sank in by at most 7 mm. No single-image test separated them (the
largest corner's error, the rectified marker's correlation with its texture, the contrast across
its edges, the quad's side ratio, the IPPE ratio, the jump from the last pose all overlap), but an
object cannot be inside the table: with ``torso_in_world`` given (the robot knows where its torso
is, and the scene where the table top is), a detection whose object's lowest point (its shape at
the estimated orientation, :class:`Support`) is below its support -- the table top, or the top of
the static object a static object lies on (a checkbox on the whiteboard) -- is moved back along
the viewing ray until it touches it (``Detection.support_correction``: by how much). That is the
nearest pose along the direction in which the estimate is uncertain that is physically possible;
it only ever moves an estimate toward the true pose when the error is a depth error and the object
is on or above its support. Measured on the benchmark's 1207 detections: the 9 wrong ones come
within 0.4-2.5 mm, the largest error of the 1183 good ones goes from 9.6 to 5.4 mm; on the table
scene's lying leg (``--table``, static grid) the 95th percentile of its position error goes from
8.7 to 3.6 mm, the largest from 17 to 5 mm. It takes the table top to be solid: where the simulated
object is itself inside it (while the table teacher screws in the leg of ta_01's configuration, the
simulated tabletop tips by 6-9 deg with its corner at the hole, where the other hand presses,
~12 mm inside the table), the detection is put on the surface, 12-16 mm from the simulator's pose
(the pose without the constraint is within 2.5 mm).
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
# all 1183 good ones; the support constraint (module docstring) brings those 9 within 2.5 mm. The
# earlier 0.3 px dropped valid detections in plain view (0.33-0.46 px around the red block at
# (0.63, 0.23), yaw 15 deg). The table-assembly objects (bench_fiducial_limit.py --table, issue 12)
# stay inside it: their good plain-view detections over the three trial groups have errors up to
# 0.34 px (the leg's 3 cm marker; the tabletop's 0.17 px), good ones during the table teacher up
# to 0.44 px; no good detection dropped.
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
    support_correction: float = 0.0   # m moved back along the viewing ray out of its support (0: none)

    def __iter__(self):
        return iter((self.object_id, self.marker_id, self.pose, self.reprojection_error))


@dataclass(frozen=True)
class Support:
    """The surface an object stands on or is above (world height ``height``: the table top, or
    the top of the static object a static object lies on), and the object's shape (a scene
    object's ``shape`` and ``size``), which give its lowest point at a pose."""
    height: float
    shape: str
    size: tuple

    def lowest(self, pose_world) -> float:
        """World z of the object's lowest point at ``pose_world`` (7,)."""
        p = np.asarray(pose_world, float)
        R = quat_to_matrix(p[3:])
        up = R[2, :]                     # the world's z axis in the object's frame
        size = [float(x) for x in self.size]
        if self.shape == "cylinder":
            r, h = size
            c = abs(up[2])
            return float(p[2] - (h / 2 * c + r * np.sqrt(max(0.0, 1.0 - c * c))))
        if self.shape == "leg":          # the wooden part, and the screw's tip below it
            w, length, _, screw = size
            body = p[2] - (w / 2 * (abs(up[0]) + abs(up[1])) + length / 2 * abs(up[2]))
            return float(min(body, p[2] - (length / 2 + screw) * up[2]))
        h = np.asarray(size[:3], float) / 2   # box, container
        return float(p[2] - np.abs(up) @ h)


def scene_supports(scene) -> dict[int, Support]:
    """{marker id: :class:`Support`} of the scene's marker objects."""
    out = {}
    for mid, o in scene.marker_objects.items():
        parent = scene.object(o.attached_to) if o.attached_to else None
        height = parent.top_z if (parent is not None and parent.static and o.static) else scene.table.height
        out[mid] = Support(float(height), o.shape, tuple(float(x) for x in o.size))
    return out


def scene_rest_up(scene) -> dict[int, np.ndarray]:
    """{marker id: the axis (unit, object frame) of the scene's marker object that points up at
    its pose in the scene}: (0, 0, 1) for an upright object, the leg's upward face for the
    table-assembly leg lying on its side (the prior of an ambiguous pose with no history)."""
    return {mid: quat_to_matrix(o.pose[3:])[2, :].copy() for mid, o in scene.marker_objects.items()}


def _rodrigues_pose(rvec, tvec) -> np.ndarray:
    R, _ = cv2.Rodrigues(np.asarray(rvec, float).reshape(3, 1))
    return np.concatenate([np.asarray(tvec, float).reshape(3), matrix_to_quat(R)])


class FiducialDetector:
    """ArUco detection and per-marker pose estimation (IPPE square) in the torso frame."""

    def __init__(self, K, marker_sizes: Mapping[int, float],
                 objects: Mapping[int, tuple[str, np.ndarray]] | None = None, dist_coeffs=None,
                 max_reprojection_error: float = 2.0, ambiguity_ratio: float = DEFAULT_AMBIGUITY_RATIO, blur_ksize: int = 3,
                 supports: Mapping[int, Support] | None = None, rest_up: Mapping[int, np.ndarray] | None = None):
        self.K = np.asarray(K, float)
        if self.K.shape != (3, 3):
            raise ValueError(f"K must be 3x3, got {self.K.shape}")
        self.marker_sizes = {int(k): float(v) for k, v in marker_sizes.items()}
        self.objects = {int(k): (str(v[0]), np.asarray(v[1], float)) for k, v in (objects or {}).items()}
        self.dist = np.zeros(5) if dist_coeffs is None else np.asarray(dist_coeffs, float)
        self.max_reprojection_error = float(max_reprojection_error)
        self.ambiguity_ratio = float(ambiguity_ratio)
        self.blur_ksize = int(blur_ksize)
        self.supports = dict(supports or {})   # marker id -> Support (the support constraint; none: off)
        # marker id -> the object axis that points up when it rests (the prior; none: the object's z)
        self.rest_up = {int(k): np.asarray(v, float) / np.linalg.norm(v) for k, v in (rest_up or {}).items()}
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
        kw.setdefault("supports", scene_supports(scene))
        kw.setdefault("rest_up", scene_rest_up(scene))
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

    def detect(self, rgb: np.ndarray, camera_pose_in_torso, rejected: list | None = None,
               torso_in_world=None) -> list[Detection]:
        """Object poses (torso frame) for every known marker visible in ``rgb``.

        Markers whose chosen pose's reprojection error exceeds ``max_reprojection_error`` are not
        returned; with a ``rejected`` list they are appended to it (as Detections, their error
        included), so that a caller can say an object was seen and why it was dropped.
        ``torso_in_world`` (7,): the torso's pose in the world, for the support constraint
        (module docstring; None: not applied).
        """
        out = []
        for corners, mid in zip(*self.detect_markers(rgb)):
            d, accepted = self.estimate(corners, mid, camera_pose_in_torso, torso_in_world)
            if accepted:
                out.append(d)
            elif rejected is not None and d is not None:
                rejected.append(d)
        return out

    def estimate(self, corners: np.ndarray, marker_id: int, camera_pose_in_torso,
                 torso_in_world=None) -> tuple[Detection | None, bool]:
        """(Detection, accepted) for one marker's image corners (4, 2): the IPPE solution chosen
        as the module docstring says, moved out of its support (with ``torso_in_world``);
        accepted when its reprojection error is within ``max_reprojection_error`` (then it
        becomes the marker's history). (None, False): no pose."""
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
            else:       # resting: the object's up axis (rest_up) closest to the torso's z
                up = self.rest_up.get(mid, np.array([0.0, 0.0, 1.0]))
                choice = max(poses[:2], key=lambda p: float(quat_to_matrix(p[0][3:])[2, :] @ up))
        obj_t, marker_t, err = choice
        moved = 0.0
        if torso_in_world is not None and mid in self.supports:
            obj_t, marker_t, moved = out_of_support(self.supports[mid], obj_t, marker_t, cam, torso_in_world)
        d = Detection(oid, mid, obj_t, err, marker_t, np.asarray(corners, float), support_correction=moved)
        if not err <= self.max_reprojection_error:
            return d, False
        self._last[mid] = obj_t
        return d, True


def _translated(pose: np.ndarray, shift: np.ndarray) -> np.ndarray:
    out = np.array(pose, float)
    out[:3] += shift
    return out


def out_of_support(support: Support, obj_t, marker_t, cam_t, torso_in_world):
    """(object pose, marker pose, distance moved): both poses moved toward the camera along the
    ray through the marker until the object's lowest point is on its support (unchanged when it
    is not below it, or when the ray does not go down: no move along it can lift the object)."""
    torso = np.asarray(torso_in_world, float)
    sink = support.height - support.lowest(pose_compose(torso, obj_t))
    if not sink > 0:
        return obj_t, marker_t, 0.0
    ray = np.asarray(marker_t[:3], float) - np.asarray(cam_t[:3], float)
    ray /= np.linalg.norm(ray)
    down = -float(quat_to_matrix(torso[3:])[2, :] @ ray)   # how fast the ray goes down, per m along it
    if down <= 1e-3:
        return obj_t, marker_t, 0.0
    t = sink / down
    return _translated(obj_t, -t * ray), _translated(marker_t, -t * ray), float(t)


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
