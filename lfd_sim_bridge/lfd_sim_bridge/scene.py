"""Scenes for the simulated PR2: a table, task objects with fiducial markers, camera settings.

A scene is read from YAML (built-ins in ``data/scenes/``: ``"pick_and_place"`` (thesis Ch. 4.5.1:
a small red block and a larger green block) and ``"whiteboard"`` (thesis Ch. 4.5.3: a marker in a
holder with a fiducial on its front, and three checkboxes "robot", "male", "female" on a
whiteboard, each with its own fiducial one inch to its left)) and ``"table_assembly"`` (thesis
Ch. 5.4.1: an upside-down tabletop with a threaded hole and a table leg with its screw, each with
a fiducial; :mod:`lfd_sim_bridge.table_assembly`).

API::

    scene = load_scene("pick_and_place")          # or a path to a .yaml file
    scene.object("red_block") -> SceneObject
    scene2 = scene.with_object_poses({"red_block": {"position": [0.6, 0.3], "yaw_deg": 20}})
    scene2 = scene.with_object_poses({"red_block": np.array([x, y, z, qx, qy, qz, qw])})  # world frame
    text = scene.to_yaml();  load_scene(path_of_that_text) == scene
    name, configs = load_configurations("configs.yaml")   # per-trial object poses (lfd demo --configurations)

Frames and units: the world frame has z up; the robot's ``base_footprint`` sits at
``robot.base`` (default the origin, facing +x). All positions are metres in the world frame.
An object pose is written as::

    pose: {position: [x, y, z], yaw_deg: 30}            # rotation about the world z axis, degrees
    pose: {position: [x, y], yaw_deg: 30}               # z omitted: resting on the table top
    pose: {position: [x, y, z], quaternion: [qx, qy, qz, qw]}

Object fields: ``id``, ``shape`` (``box``: size [x, y, z]; ``cylinder``: size [radius, height];
``container``: an open-top box, size [x, y, z], ``wall`` thickness; ``leg``: a square table leg
with a screw protruding from its -z end, size [width, length, screw diameter, screw length], its
frame at the centre of the wooden part, see :mod:`lfd_sim_bridge.table_assembly`), ``rgba``, ``mass`` (kg; 0 means
static, fixed in place), ``friction``, ``pose`` (of the object's centre), and optionally ``marker``:
``{id: <ArUco DICT_4X4_50 id>, size: <black square side, m>, face: top|front|back|left|right}`` or
``{id, size, offset: {position: [...], quaternion: [...]}}`` (marker pose in the object frame; the
marker's z axis points out of the face, its x axis to the right as seen when facing it), and
``attached_to: <id of an object listed before>``: the object moves with that one when only the
parent is given a new pose (the pen in its holder, checkboxes on the whiteboard); a 2-number
position of an attached object rests it on top of its parent instead of the table.
"front" faces the robot (-x for an object with zero yaw), "left" is +y.

A configurations file for ``lfd demo --configurations FILE.yaml``::

    scene: pick_and_place
    configurations:
      - red_block: {position: [0.62, 0.28], yaw_deg: 10}
        green_block: {position: [0.70, 0.02]}
      - red_block: {position: [0.55, 0.20]}
        green_block: {position: [0.75, 0.25], yaw_deg: -20}
"""
from __future__ import annotations

import copy
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import yaml

from lfd_data.geometry import matrix_to_quat, pose_compose, pose_relative, quat_normalize, quat_to_matrix
from lfd_data.model import DataError

DATA_DIR = Path(__file__).resolve().parent / "data"
SCENE_DIR = DATA_DIR / "scenes"
BUILTIN_SCENES = ("pick_and_place", "whiteboard", "table_assembly")
SHAPES = ("box", "cylinder", "container", "leg")
FACES = ("top", "front", "back", "left", "right")


class SceneError(DataError):
    """A scene or configurations file that cannot be used (the message names the file/object)."""


def yaw_quat(yaw_rad: float) -> np.ndarray:
    return np.array([0.0, 0.0, np.sin(yaw_rad / 2), np.cos(yaw_rad / 2)])


def quat_yaw(q: np.ndarray) -> float:
    """Yaw (rad) of a quaternion's x axis projected on the xy plane."""
    R = quat_to_matrix(q)
    return float(np.arctan2(R[1, 0], R[0, 0]))


@dataclass
class Marker:
    id: int
    size: float                      # side of the black square, metres
    offset: np.ndarray               # marker pose in the object frame (7,)
    face: str = ""                   # the face it was placed on ("" if given as an offset)


@dataclass
class SceneObject:
    id: str
    shape: str
    size: tuple
    rgba: tuple
    mass: float
    pose: np.ndarray                 # world frame (7,)
    friction: float = 1.0
    wall: float = 0.005              # container wall thickness
    marker: Marker | None = None
    attached_to: str = ""            # moves with this object (e.g. the pen in its holder)
    attach_offset: np.ndarray | None = None   # pose in the parent's frame

    @property
    def top_z(self) -> float:
        return float(self.pose[2] + self.half_height)

    @property
    def static(self) -> bool:
        return self.mass <= 0.0

    @property
    def half_height(self) -> float:
        if self.shape == "leg":        # standing upright on its screw's tip
            return float(self.size[1] / 2 + self.size[3])
        return float(self.size[1] / 2 if self.shape == "cylinder" else self.size[2] / 2)

    @property
    def half_extents(self) -> np.ndarray:
        if self.shape == "cylinder":
            r, h = self.size
            return np.array([r, r, h / 2])
        if self.shape == "leg":        # the wooden part (the screw protrudes below it)
            return np.array([self.size[0] / 2, self.size[0] / 2, self.size[1] / 2])
        return np.asarray(self.size, float) / 2


@dataclass
class Table:
    size: tuple = (0.7, 1.2, 0.04)   # x, y, thickness
    position: tuple = (0.75, 0.0)    # centre of the top, world x, y
    height: float = 0.75             # top surface height
    rgba: tuple = (0.55, 0.40, 0.25, 1.0)


@dataclass
class CameraSettings:
    width: int = 640
    height: int = 480
    fov_deg: float = 36.0            # vertical field of view
    near: float = 0.05
    far: float = 4.0
    noise_std: float = 2.0           # sensor noise, grey levels (std of a Gaussian per pixel/channel)


@dataclass
class RobotSettings:
    base: np.ndarray = field(default_factory=lambda: np.array([0.0, 0, 0, 0, 0, 0, 1]))
    torso_lift: float = 0.2          # m, 0 .. 0.33
    head_pan: float = 0.25           # rad
    head_tilt: float = 0.88          # rad, positive looks down


@dataclass
class Scene:
    name: str
    table: Table
    objects: list[SceneObject]
    robot: RobotSettings = field(default_factory=RobotSettings)
    camera: CameraSettings = field(default_factory=CameraSettings)
    source: str = ""                 # file it came from

    def object(self, object_id: str) -> SceneObject:
        for o in self.objects:
            if o.id == object_id:
                return o
        raise SceneError(f"scene {self.name!r} has no object {object_id!r} "
                         f"(objects: {', '.join(self.object_ids)})")

    @property
    def object_ids(self) -> list[str]:
        return [o.id for o in self.objects]

    @property
    def marker_sizes(self) -> dict[int, float]:
        return {o.marker.id: o.marker.size for o in self.objects if o.marker is not None}

    @property
    def marker_objects(self) -> dict[int, SceneObject]:
        return {o.marker.id: o for o in self.objects if o.marker is not None}

    def with_object_poses(self, poses: Mapping[str, Any]) -> "Scene":
        """A copy with some objects moved; values are world poses (7,) or pose dicts (see module doc)."""
        new = copy.deepcopy(self)
        for oid in poses:
            new.object(oid)
        # Parents first, then objects resting on/in them follow unless given their own pose.
        order = sorted(new.objects, key=lambda o: bool(o.attached_to))
        for obj in order:
            where = f"scene {self.name!r}, object {obj.id!r}"
            if obj.id in poses:
                support = new.object(obj.attached_to).top_z if obj.attached_to else new.table.height
                obj.pose = _parse_pose(poses[obj.id], obj, support, where)
            elif obj.attached_to and obj.attached_to in poses:
                obj.pose = pose_compose(new.object(obj.attached_to).pose, obj.attach_offset)
        return new

    def to_dict(self) -> dict:
        def pose_dict(p):
            return {"position": [round(float(v), 6) for v in p[:3]],
                    "quaternion": [round(float(v), 8) for v in p[3:]]}
        objs = []
        for o in self.objects:
            d = {"id": o.id, "shape": o.shape, "size": [float(s) for s in o.size],
                 "rgba": [float(c) for c in o.rgba], "mass": float(o.mass), "friction": float(o.friction),
                 "pose": pose_dict(o.pose)}
            if o.shape == "container":
                d["wall"] = float(o.wall)
            if o.attached_to:
                d["attached_to"] = o.attached_to
            if o.marker is not None:
                d["marker"] = {"id": int(o.marker.id), "size": float(o.marker.size),
                               "offset": pose_dict(o.marker.offset)}
            objs.append(d)
        r = self.robot
        return {
            "name": self.name,
            "robot": {"base": pose_dict(r.base), "torso_lift": float(r.torso_lift),
                      "head_pan": float(r.head_pan), "head_tilt": float(r.head_tilt)},
            "camera": {"width": int(self.camera.width), "height": int(self.camera.height),
                       "fov_deg": float(self.camera.fov_deg), "near": float(self.camera.near),
                       "far": float(self.camera.far), "noise_std": float(self.camera.noise_std)},
            "table": {"size": [float(s) for s in self.table.size],
                      "position": [float(s) for s in self.table.position],
                      "height": float(self.table.height), "rgba": [float(c) for c in self.table.rgba]},
            "objects": objs,
        }

    def to_yaml(self) -> str:
        return yaml.safe_dump(self.to_dict(), sort_keys=False, default_flow_style=None)


# -- parsing ------------------------------------------------------------------------------------

def _floats(value, n, what, where) -> tuple:
    try:
        out = tuple(float(v) for v in value)
    except (TypeError, ValueError):
        raise SceneError(f"{where}: {what} must be a list of numbers, got {value!r}") from None
    if n is not None and len(out) not in (n if isinstance(n, tuple) else (n,)):
        raise SceneError(f"{where}: {what} must have {n} numbers, got {len(out)}")
    if not all(np.isfinite(out)):
        raise SceneError(f"{where}: {what} must be finite, got {value!r}")
    return out


def _parse_pose(spec, obj: SceneObject | None, support_z: float | None, where: str) -> np.ndarray:
    if isinstance(spec, np.ndarray) or (isinstance(spec, (list, tuple)) and len(spec) == 7):
        p = np.asarray(_floats(spec, 7, "pose", where))
        return np.concatenate([p[:3], quat_normalize(p[3:])])
    if not isinstance(spec, Mapping):
        raise SceneError(f"{where}: a pose must be a mapping with 'position' (and 'yaw_deg' or "
                         f"'quaternion') or 7 numbers, got {spec!r}")
    unknown = set(spec) - {"position", "yaw_deg", "quaternion"}
    if unknown:
        raise SceneError(f"{where}: unknown pose keys {sorted(unknown)}")
    if "position" not in spec:
        raise SceneError(f"{where}: pose needs a 'position'")
    pos = list(_floats(spec["position"], (2, 3), "position", where))
    if len(pos) == 2:
        if obj is None or support_z is None:
            raise SceneError(f"{where}: position needs 3 numbers here")
        pos.append(support_z + obj.half_height)
    if "quaternion" in spec and "yaw_deg" in spec:
        raise SceneError(f"{where}: give either 'yaw_deg' or 'quaternion', not both")
    if "quaternion" in spec:
        q = np.asarray(_floats(spec["quaternion"], 4, "quaternion", where))
        if np.linalg.norm(q) < 1e-9:
            raise SceneError(f"{where}: zero quaternion")
        q = quat_normalize(q)
    else:
        q = yaw_quat(np.deg2rad(float(spec.get("yaw_deg", 0.0))))
    return np.concatenate([np.asarray(pos, float), q])


def _face_offset(obj: SceneObject, face: str, where: str) -> np.ndarray:
    """Marker pose on a face of the object (marker z out of the face, x to the viewer's right)."""
    hx, hy, hz = obj.half_extents
    eps = 0.0005
    if face == "top":       # z up, x towards -y (right as seen from the robot looking at it), y = +x
        R = np.array([[0, 1, 0], [-1, 0, 0], [0, 0, 1]], float)
        t = (0, 0, hz + eps)
    elif face == "front":   # facing -x (the robot): z = -x, x = -y, y = +z
        R = np.array([[0, 0, -1], [-1, 0, 0], [0, 1, 0]], float)
        t = (-(hx + eps), 0, 0)
    elif face == "back":
        R = np.array([[0, 0, 1], [1, 0, 0], [0, 1, 0]], float)
        t = (hx + eps, 0, 0)
    elif face == "left":    # facing +y
        R = np.array([[-1, 0, 0], [0, 0, 1], [0, 1, 0]], float)
        t = (0, hy + eps, 0)
    elif face == "right":
        R = np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]], float)
        t = (0, -(hy + eps), 0)
    else:
        raise SceneError(f"{where}: marker face must be one of {FACES}, got {face!r}")
    return np.concatenate([np.asarray(t, float), matrix_to_quat(R)])


def _parse_object(d: Mapping, table: Table, where: str, parsed: Mapping[str, SceneObject]) -> SceneObject:
    if not isinstance(d, Mapping) or "id" not in d:
        raise SceneError(f"{where}: each object needs an 'id'")
    oid = str(d["id"])
    where = f"{where}, object {oid!r}"
    shape = d.get("shape", "box")
    if shape not in SHAPES:
        raise SceneError(f"{where}: shape must be one of {SHAPES}, got {shape!r}")
    size = _floats(d.get("size"), {"cylinder": 2, "leg": 4}.get(shape, 3), "size", where)
    if min(size) <= 0:
        raise SceneError(f"{where}: sizes must be positive, got {size}")
    rgba = _floats(d.get("rgba", (0.7, 0.7, 0.7, 1.0)), 4, "rgba", where)
    mass = float(d.get("mass", 0.1))
    if not np.isfinite(mass) or mass < 0:
        raise SceneError(f"{where}: mass must be >= 0 (0 = static), got {mass}")
    obj = SceneObject(id=oid, shape=shape, size=size, rgba=rgba, mass=mass, pose=np.zeros(7),
                      friction=float(d.get("friction", 1.0)), wall=float(d.get("wall", 0.005)))
    obj.attached_to = str(d.get("attached_to", ""))
    if obj.attached_to and obj.attached_to not in parsed:
        raise SceneError(f"{where}: attached_to {obj.attached_to!r} must name an object listed before it")
    support = parsed[obj.attached_to].top_z if obj.attached_to else table.height
    obj.pose = _parse_pose(d.get("pose", {"position": list(table.position)}), obj, support, where)
    m = d.get("marker")
    if m is not None:
        if not isinstance(m, Mapping) or "id" not in m or "size" not in m:
            raise SceneError(f"{where}: marker needs 'id' and 'size'")
        mid, msize = int(m["id"]), float(m["size"])
        if not 0 <= mid < 50:
            raise SceneError(f"{where}: marker id must be in 0..49 (DICT_4X4_50), got {mid}")
        if "offset" in m:
            off = _parse_pose(m["offset"], None, None, where + " marker offset")
            face = ""
        else:
            face = str(m.get("face", "top"))
            off = _face_offset(obj, face, where)
        obj.marker = Marker(id=mid, size=msize, offset=off, face=face)
    return obj


def scene_from_dict(d: Mapping, source: str = "") -> Scene:
    where = f"scene file {source}" if source else "scene"
    if not isinstance(d, Mapping):
        raise SceneError(f"{where}: top level must be a mapping")
    t = d.get("table", {}) or {}
    table = Table(size=_floats(t.get("size", Table.size), 3, "table size", where),
                  position=_floats(t.get("position", Table.position), 2, "table position", where),
                  height=float(t.get("height", Table.height)),
                  rgba=_floats(t.get("rgba", Table.rgba), 4, "table rgba", where))
    r = d.get("robot", {}) or {}
    robot = RobotSettings(
        base=_parse_pose(r.get("base", {"position": [0, 0, 0]}), None, None, where + " robot base"),
        torso_lift=float(r.get("torso_lift", 0.2)), head_pan=float(r.get("head_pan", 0.25)),
        head_tilt=float(r.get("head_tilt", 0.88)))
    if not 0.0 <= robot.torso_lift <= 0.33:
        raise SceneError(f"{where}: torso_lift must be within 0 .. 0.33 m, got {robot.torso_lift}")
    c = d.get("camera", {}) or {}
    cam = CameraSettings(width=int(c.get("width", 640)), height=int(c.get("height", 480)),
                         fov_deg=float(c.get("fov_deg", 36.0)), near=float(c.get("near", 0.05)),
                         far=float(c.get("far", 4.0)), noise_std=float(c.get("noise_std", 2.0)))
    if cam.width < 16 or cam.height < 16 or not 1.0 < cam.fov_deg < 170.0 or cam.noise_std < 0:
        raise SceneError(f"{where}: camera needs width/height >= 16, 1 < fov_deg < 170, noise_std >= 0")
    raw = d.get("objects") or []
    if not isinstance(raw, list):
        raise SceneError(f"{where}: 'objects' must be a list")
    objs: list[SceneObject] = []
    for o in raw:
        objs.append(_parse_object(o, table, where, {x.id: x for x in objs}))
    ids = [o.id for o in objs]
    if len(set(ids)) != len(ids):
        raise SceneError(f"{where}: duplicate object ids in {ids}")
    byid = {o.id: o for o in objs}
    for o in objs:
        if o.attached_to:
            if o.attached_to not in byid or byid[o.attached_to].attached_to:
                raise SceneError(f"{where}, object {o.id!r}: attached_to must name a top-level object, "
                                 f"got {o.attached_to!r}")
            o.attach_offset = pose_relative(byid[o.attached_to].pose, o.pose)
    mids = [o.marker.id for o in objs if o.marker is not None]
    if len(set(mids)) != len(mids):
        raise SceneError(f"{where}: duplicate marker ids in {mids}")
    return Scene(name=str(d.get("name", Path(source).stem if source else "scene")), table=table,
                 objects=objs, robot=robot, camera=cam, source=source)


def load_scene(name_or_path: str | Path) -> Scene:
    """A built-in scene by name ("pick_and_place", "whiteboard") or a scene YAML file."""
    s = str(name_or_path)
    path = SCENE_DIR / f"{s}.yaml" if s in BUILTIN_SCENES else Path(s)
    try:
        d = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise SceneError(f"cannot read scene {s!r} ({path}): {exc.strerror or exc}; "
                         f"built-in scenes: {', '.join(BUILTIN_SCENES)}") from None
    except yaml.YAMLError as exc:
        raise SceneError(f"scene file {path} is not valid YAML: {exc}") from None
    return scene_from_dict(d, source=str(path))


def load_configurations(path: str | Path) -> tuple[str, list[dict[str, Any]]]:
    """(scene name or path, [ {object_id: pose spec}, ... ]) from a configurations YAML file."""
    path = Path(path)
    try:
        d = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise SceneError(f"cannot read configurations file {path}: {exc.strerror or exc}") from None
    except yaml.YAMLError as exc:
        raise SceneError(f"configurations file {path} is not valid YAML: {exc}") from None
    if not isinstance(d, Mapping) or not isinstance(d.get("configurations"), list):
        raise SceneError(f"configurations file {path}: needs 'scene' and a list 'configurations'")
    scene_name = str(d.get("scene", "pick_and_place"))
    scene = load_scene(scene_name)
    if not d["configurations"]:
        raise SceneError(f"configurations file {path}: the list 'configurations' is empty")
    configs = []
    for i, c in enumerate(d["configurations"]):
        if not isinstance(c, Mapping):
            raise SceneError(f"configurations file {path}: entry {i} must map object ids to poses")
        # validates ids and poses now, with a clear message, and that the objects can stand there
        check_configuration(scene.with_object_poses(c), f"configurations file {path}, configuration {i + 1}")
        configs.append(dict(c))
    return scene_name, configs


def object_pose_on_top(base: SceneObject, top: SceneObject, base_pose: np.ndarray | None = None) -> np.ndarray:
    """World pose of ``top`` resting centred on ``base`` (same yaw)."""
    bp = base.pose if base_pose is None else base_pose
    return pose_compose(bp, np.array([0, 0, base.half_height + top.half_height, 0, 0, 0, 1.0]))


def _footprint_overlap(a: SceneObject, b: SceneObject, margin: float = 0.0) -> bool:
    """Do the (yawed) rectangular footprints of ``a`` and ``b`` overlap? (separating-axis test)"""
    corners, axes = [], []
    for o in (a, b):
        yaw = quat_yaw(o.pose[3:])
        c, s = np.cos(yaw), np.sin(yaw)
        ux, uy = np.array([c, s]), np.array([-s, c])
        hx, hy = o.half_extents[:2] + margin
        corners.append(np.array([o.pose[:2] + sx * hx * ux + sy * hy * uy for sx in (-1, 1) for sy in (-1, 1)]))
        axes += [ux, uy]
    for axis in axes:
        pa, pb = corners[0] @ axis, corners[1] @ axis
        if pa.max() <= pb.min() or pb.max() <= pa.min():
            return False
    return True


def _vertical_half_extent(o: SceneObject) -> float:
    """Half the object's height as it is posed (its box, rotated; an upright leg's screw counts)."""
    rot = quat_to_matrix(np.asarray(o.pose[3:], float))
    h = float(np.abs(rot[2, :]) @ o.half_extents)
    upright = abs(rot[2, 2]) > 0.99
    return max(h, o.half_height) if upright else h


def check_configuration(scene: Scene, where: str = "configuration") -> Scene:
    """Refuse object poses a real table could not hold: an object (not attached to another) whose
    centre is off the table top, whose bottom is below the table top (more than 5 mm), or which
    overlaps another object (footprints intersect and their heights overlap). Returns ``scene``."""
    t = scene.table
    lo = np.asarray(t.position, float) - np.asarray(t.size[:2], float) / 2
    hi = np.asarray(t.position, float) + np.asarray(t.size[:2], float) / 2
    free = [o for o in scene.objects if not o.attached_to]
    for o in free:
        x, y, z = (float(v) for v in o.pose[:3])
        if not (lo[0] <= x <= hi[0] and lo[1] <= y <= hi[1]):
            raise SceneError(f"{where}: {o.id} at ({x:.3f}, {y:.3f}) is off the table (its top spans x {lo[0]:.2f} .. "
                             f"{hi[0]:.2f}, y {lo[1]:.2f} .. {hi[1]:.2f} m)")
        bottom = z - _vertical_half_extent(o)
        if bottom < t.height - 0.005:
            raise SceneError(f"{where}: {o.id}'s bottom is {100 * (t.height - bottom):.1f} cm below the table top "
                             f"(z {z:.3f} m)")
    for i, a in enumerate(free):
        for b in free[i + 1:]:
            ha, hb = _vertical_half_extent(a), _vertical_half_extent(b)
            za, zb = (a.pose[2] - ha, a.pose[2] + ha), (b.pose[2] - hb, b.pose[2] + hb)
            if za[0] < zb[1] - 1e-3 and zb[0] < za[1] - 1e-3 and _footprint_overlap(a, b):
                raise SceneError(f"{where}: {a.id} at ({a.pose[0]:.3f}, {a.pose[1]:.3f}) and {b.id} at "
                                 f"({b.pose[0]:.3f}, {b.pose[1]:.3f}) overlap")
    return scene
