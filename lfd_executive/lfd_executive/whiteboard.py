"""Judging the whiteboard survey (thesis Ch. 4.5.3) from ground-truth object poses: was an X drawn
inside the "robot" checkbox, and nothing in the "male" and "female" ones?

Pure (NumPy, no rclpy). Input: a time series of object poses ``[(t, {object_id: pose}), ...]``
with poses (x, y, z, qx, qy, qz, qw) all in one frame (the torso frame of
``/fiducials/ground_truth``, or the simulator's world frame in-process: only relative poses
matter). The objects used: the pen ``marker``, the board ``whiteboard`` and the checkboxes
``checkbox_<label>``; their sizes come from the scene.

Pen tip
    The pen is the scene's cylinder ``marker`` (size = radius, length L). PyBullet's cylinder axis
    is its local z; the pen stands upright, writing end down, in its holder and the teacher grasps
    and draws with it upright, so the tip is the centre of the cylinder's bottom face: the point
    (0, 0, -L/2) of the pen's frame.
Contact
    The simulated pen has no ink and no compliance, so "touching" is geometric: a sample is in
    contact when the tip is over the board (inside its top face's outline) and at most
    ``contact_tol`` (5 mm) above the surface under it, the checkbox's top face where the tip is
    over a checkbox (they are 2 mm thick), else the board's top face. The scripted teacher draws
    2 mm above that surface and hovers 2-3.5 cm above it between strokes.
Strokes
    Maximal runs of consecutive contact samples (a gap of more than ``max_gap`` s between two
    contact samples also ends a stroke).
The X (the success criterion)
    Two strokes, each a *box stroke*: at least 2 contact samples, at least 80 % of them inside the
    robot box grown by ``margin`` (4 mm: an X that overruns the printed square by a few mm still
    reads as an X in that box) and a chord (its first to its last contact point in the grown box)
    at least ``min_chord`` (1.5 cm, half the box's side) long, whose chords cross at a point
    inside the box itself at an angle of at least ``min_angle_deg`` (45 deg). And no contact
    sample inside the other checkboxes (their exact outline). Contacts elsewhere on the board are
    reported but do not fail the trial.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping, Sequence

import numpy as np

from lfd_data import DataError
from lfd_data.geometry import point_in_frame, pose_compose

PEN, BOARD, BOX_PREFIX, TARGET = "marker", "whiteboard", "checkbox_", "robot"


@dataclass
class BoardGeometry:
    """Sizes that the judge needs, from the scene: pen length, board and checkbox half-extents."""

    pen_length: float
    board_half: np.ndarray                          # (3,) half extents of the board
    boxes: dict[str, np.ndarray]                    # label -> (3,) half extents, e.g. "robot"

    @classmethod
    def from_scene(cls, scene) -> "BoardGeometry":
        ids = list(scene.object_ids)
        for need in (PEN, BOARD):
            if need not in ids:
                raise DataError(f"whiteboard judge: the scene has no object {need!r} (it has {sorted(ids)})")
        pen = scene.object(PEN)
        if pen.shape != "cylinder":
            raise DataError(f"whiteboard judge: the pen {PEN!r} must be a cylinder, got {pen.shape!r}")
        boxes = {i[len(BOX_PREFIX):]: np.asarray(scene.object(i).half_extents, float) for i in ids if i.startswith(BOX_PREFIX)}
        if TARGET not in boxes:
            raise DataError(f"whiteboard judge: the scene has no checkbox {BOX_PREFIX + TARGET!r}")
        return cls(float(pen.size[1]), np.asarray(scene.object(BOARD).half_extents, float), boxes)


@dataclass
class TipTrace:
    """The pen tip over time: positions in the board frame, height above the surface under it,
    contact flags, and the checkbox each sample lies over ("" = none)."""

    times: np.ndarray                               # (N,)
    tip_board: np.ndarray                           # (N, 3) tip in the board frame
    height: np.ndarray                              # (N,) above the surface under the tip, m
    contact: np.ndarray                             # (N,) bool
    in_box: dict[str, np.ndarray]                   # label -> (N, 2) tip in that box's frame (x, y)
    strokes: list[np.ndarray] = field(default_factory=list)  # index arrays of the contact runs


def pen_tip(pen_pose: np.ndarray, pen_length: float) -> np.ndarray:
    """The writing end of the pen: (0, 0, -L/2) in the pen's (cylinder's) frame."""
    return pose_compose(np.asarray(pen_pose, float), np.array([0.0, 0.0, -pen_length / 2, 0, 0, 0, 1.0]))[:3]


def tip_trace(samples: Sequence[tuple[float, Mapping[str, np.ndarray]]], geometry: BoardGeometry,
              contact_tol: float = 0.005, max_gap: float = 0.5) -> TipTrace:
    """The pen tip's path, its contacts with the board and its strokes (see module doc)."""
    rows = [(float(t), p) for t, p in samples if PEN in p and BOARD in p]
    if not rows:
        raise DataError("whiteboard judge: no sample has both the pen and the board")
    n = len(rows)
    times = np.array([t for t, _ in rows])
    tips = np.empty((n, 3))
    height = np.empty(n)
    in_box = {b: np.full((n, 2), np.nan) for b in geometry.boxes}
    for k, (_, poses) in enumerate(rows):
        tip = pen_tip(poses[PEN], geometry.pen_length)
        tips[k] = point_in_frame(np.asarray(poses[BOARD], float), tip)
        surface = geometry.board_half[2]                          # board top, board frame
        for b, half in geometry.boxes.items():
            box_pose = poses.get(BOX_PREFIX + b)
            if box_pose is None:
                continue
            rel = point_in_frame(np.asarray(box_pose, float), tip)
            in_box[b][k] = rel[:2]
            if np.all(np.abs(rel[:2]) <= half[:2]):              # over this box: its top face
                surface = tips[k, 2] - (rel[2] - half[2])
        height[k] = tips[k, 2] - surface
    over_board = np.all(np.abs(tips[:, :2]) <= geometry.board_half[:2], axis=1)
    contact = over_board & (height <= contact_tol)
    strokes, run = [], []
    for k in np.flatnonzero(contact):
        if run and (k != run[-1] + 1 or times[k] - times[run[-1]] > max_gap):
            strokes.append(np.array(run))
            run = []
        run.append(k)
    if run:
        strokes.append(np.array(run))
    return TipTrace(times, tips, height, contact, in_box, strokes)


def _inside(xy: np.ndarray, half: np.ndarray, margin: float = 0.0) -> np.ndarray:
    return np.all(np.abs(xy) <= half[:2] + margin, axis=-1)


def _crossing(a0, a1, b0, b1):
    """Intersection point of segments a0-a1 and b0-b1 (None if they do not cross) and their angle."""
    da, db = a1 - a0, b1 - b0
    den = da[0] * db[1] - da[1] * db[0]
    angle = float(np.degrees(np.arccos(min(1.0, abs(da @ db) / (np.linalg.norm(da) * np.linalg.norm(db))))))
    if abs(den) < 1e-12:
        return None, angle
    w = b0 - a0
    s = (w[0] * db[1] - w[1] * db[0]) / den
    u = (w[0] * da[1] - w[1] * da[0]) / den
    if not (0.0 <= s <= 1.0 and 0.0 <= u <= 1.0):
        return None, angle
    return a0 + s * da, angle


def judge_whiteboard(geometry_or_scene, samples: Sequence[tuple[float, Mapping[str, np.ndarray]]],
                     contact_tol: float = 0.005, margin: float = 0.004, min_chord: float = 0.015,
                     min_angle_deg: float = 45.0) -> tuple[bool, str]:
    """(success, detail): an X inside the robot checkbox and no mark in the others (module doc)."""
    geometry = geometry_or_scene if isinstance(geometry_or_scene, BoardGeometry) else BoardGeometry.from_scene(geometry_or_scene)
    try:
        tr = tip_trace(samples, geometry, contact_tol=contact_tol)
    except DataError as exc:
        return False, str(exc)
    if not tr.strokes:
        over = np.all(np.abs(tr.tip_board[:, :2]) <= geometry.board_half[:2], axis=1)
        lowest = (f"the tip came no closer than {100 * float(np.min(tr.height[over])):.1f} cm to the surface"
                  if over.any() else "the tip was never over the board")
        return False, f"no contact of the pen with the board in {len(tr.times)} samples ({lowest})"
    half = geometry.boxes[TARGET]
    xy = tr.in_box[TARGET]
    box_strokes = []   # (stroke number, chord start, chord end)
    notes = []
    for i, idx in enumerate(tr.strokes, 1):
        inside = _inside(xy[idx], half, margin)
        if not inside.any():
            continue
        pts = xy[idx][inside]
        chord = float(np.linalg.norm(pts[-1] - pts[0]))
        frac = float(inside.mean())
        notes.append(f"stroke {i}: {len(idx)} samples, {100 * frac:.0f} % in the robot box, chord {100 * chord:.1f} cm")
        if len(pts) >= 2 and frac >= 0.8 and chord >= min_chord:
            box_strokes.append((i, pts[0], pts[-1]))
    cross = None
    for j in range(len(box_strokes)):
        for k in range(j + 1, len(box_strokes)):
            (ia, a0, a1), (ib, b0, b1) = box_strokes[j], box_strokes[k]
            p, angle = _crossing(a0, a1, b0, b1)
            if p is not None and angle >= min_angle_deg and _inside(p, half):
                cross = (ia, ib, p, angle)
                break
        if cross:
            break
    others = {}
    for b in geometry.boxes:
        if b == TARGET:
            continue
        hits = tr.contact & _inside(np.nan_to_num(tr.in_box[b], nan=np.inf), geometry.boxes[b])
        others[b] = int(hits.sum())
    elsewhere = int(sum(len(s) for s in tr.strokes)) - sum(
        int(np.sum(_inside(np.nan_to_num(tr.in_box[b], nan=np.inf)[s], geometry.boxes[b] + (margin if b == TARGET else 0))))
        for s in tr.strokes for b in geometry.boxes)
    parts = [f"{len(tr.strokes)} stroke(s) on the board"]
    if cross:
        ia, ib, p, angle = cross
        parts.append(f"an X in the robot box (strokes {ia} and {ib} cross at ({100 * p[0]:.1f}, {100 * p[1]:.1f}) cm "
                     f"from its centre at {angle:.0f} deg)")
    else:
        parts.append(f"no X in the robot box ({len(box_strokes)} stroke(s) qualify"
                     + (f"; {'; '.join(notes)})" if notes else ")"))
    marked = {b: n for b, n in others.items() if n}
    parts.append(", ".join(f"{n} contact sample(s) in the {b} box" for b, n in marked.items()) if marked
                 else f"nothing in the {' / '.join(b for b in others)} box{'es' if len(others) > 1 else ''}")
    if elsewhere > 0:
        parts.append(f"{elsewhere} contact sample(s) elsewhere on the board")
    return bool(cross) and not marked, "; ".join(parts)
