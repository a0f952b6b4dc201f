"""The fiducial reprojection-error limit, chosen from measured pose error against ground truth.

Renders the head camera of the simulated PR2 over the workspace and detects every marker with no
reprojection limit, then compares each detection's object pose with the simulator's ground truth:

1. a grid of static object poses across the table, for every task object of both scenes (each
   object moved over the grid, the others at their default poses);
2. frames at 5 Hz during scripted teacher demonstrations (moving objects, markers partly hidden by
   the arms: the detections the limit is there to drop).

A detection is *good* when its position error is <= ``--position-tolerance`` (10 mm) and its
orientation error <= ``--angle-tolerance`` (5 deg). The limit keeps every good detection of an
object in plain view (the grid), with a margin of 1.5
(:func:`lfd_sim_bridge.fiducials.choose_reprojection_limit`); printed with what it keeps and drops
of each group and the error distributions. Then the detector as the bridge runs it (that limit,
its history built from the detections it accepts) at several IPPE ambiguity ratios
(``DEFAULT_AMBIGUITY_RATIO``), without and with the support constraint (the torso's pose given, as
the bridge gives it: a detection inside the table is moved back along the viewing ray): false
rejects (good detections dropped) and false accepts (bad ones kept, with their errors) on the same
frames.

    tools/with-overlay python benchmarks/bench_fiducial_limit.py [--quick]
"""
from __future__ import annotations

import argparse
import itertools

import numpy as np

from lfd_data.geometry import quat_angle
from lfd_sim_bridge.fiducials import DEFAULT_MAX_REPROJECTION_ERROR, FiducialDetector, choose_reprojection_limit
from lfd_sim_bridge.scene import SceneError, check_configuration, load_scene
from lfd_sim_bridge.sim import Pr2Sim


RATIOS = (1.6, 2.0, 3.0, 4.0, 6.0)   # IPPE ambiguity ratios run as the bridge runs the detector
FRAMES = itertools.count()            # frame numbers (a detection is (frame, object))


def detectors(scene, sim) -> dict:
    """'all': no limit (every detection, for choosing the limit); ('bridge', r): the bridge's
    limit at ambiguity ratio r, without the support constraint; ('bridge+support', r): with it."""
    K = sim.camera_matrix()
    dets = {"all": FiducialDetector.for_scene(scene, K, max_reprojection_error=np.inf)}
    for kind, r in itertools.product(("bridge", "bridge+support"), RATIOS):
        dets[(kind, r)] = FiducialDetector.for_scene(scene, K, max_reprojection_error=DEFAULT_MAX_REPROJECTION_ERROR,
                                                     ambiguity_ratio=r)
    return dets


def measure(sim, dets, samples, case) -> None:
    rgb, K, cam = sim.render_head_camera()
    gt = sim.object_poses()
    torso = sim.torso_pose_world()
    frame = next(FRAMES)
    for name, det in dets.items():
        for d in det.detect(rgb, cam, torso_in_world=torso if name[0] == "bridge+support" else None):
            if d.object_id in gt:
                pos = float(np.linalg.norm(d.pose[:3] - gt[d.object_id][:3]))
                ang = float(np.degrees(quat_angle(d.pose[3:], gt[d.object_id][3:])))
                samples.setdefault(name, []).append((case, d.object_id, d.reprojection_error, pos, ang, frame))


def grid(scene_name: str, xs, ys, yaws, samples) -> None:
    scene = load_scene(scene_name)
    sim = Pr2Sim(scene, seed=0)
    dets = detectors(scene, sim)
    movable = [o for o in scene.objects if o.marker is not None and not o.attached_to] or \
              [o for o in scene.objects if not o.attached_to]
    for obj in movable:
        for x, y, yaw in itertools.product(xs, ys, yaws):
            try:
                configured = check_configuration(scene.with_object_poses({obj.id: {"position": [x, y], "yaw_deg": yaw}}))
            except SceneError:
                continue   # off the table or on another object
            sim.reset(configured)
            sim.step(24)
            for det in dets.values():
                det.reset()
            measure(sim, dets, samples, f"grid {scene_name}")
    sim.close()


def teacher(scene_name: str, seeds, samples) -> None:
    from lfd_sim_bridge.teacher import scripted_demonstration

    scene = load_scene(scene_name)
    sim = Pr2Sim(scene, seed=0)
    dets = detectors(scene, sim)
    for seed in seeds:
        sim.reset()
        for det in dets.values():
            det.reset()
        count = [0]

        def on_step(s):
            count[0] += 1
            if count[0] % 48 == 0:   # 5 Hz at 240 Hz physics, as the bridge renders
                measure(s, dets, samples, f"teacher {scene_name}")

        for m in scripted_demonstration(scene_name, sim, seed):
            sim.execute(m.arm, m.times - m.times[0], m.q, m.gripper, on_step=on_step)
    sim.close()


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--position-tolerance", type=float, default=0.010, help="m")
    ap.add_argument("--angle-tolerance", type=float, default=5.0, help="deg")
    args = ap.parse_args()
    by_detector: dict = {}   # detector name -> [(case, object, reprojection error, position error, angle error, frame)]
    samples = by_detector
    n = 3 if args.quick else 5
    grid("pick_and_place", np.linspace(0.48, 0.85, n), np.linspace(-0.2, 0.4, n + 1), (-30.0, 0.0, 30.0), samples)
    # the configuration region of issue 14 (green block at (0.61, 0.08), red at (0.63, 0.23), yaw 15 deg)
    grid("pick_and_place", (0.59, 0.61, 0.63), (0.06, 0.08, 0.10, 0.21, 0.23, 0.25), (10.0, 15.0, 20.0), samples)
    grid("whiteboard", np.linspace(0.48, 0.8, n), np.linspace(-0.15, 0.4, n), (-20.0, 0.0, 20.0), samples)
    teacher("pick_and_place", range(1 if args.quick else 3), samples)
    teacher("whiteboard", range(1 if args.quick else 2), samples)
    samples = by_detector["all"]
    err = np.array([s[2] for s in samples])
    pos = np.array([s[3] for s in samples])
    ang = np.array([s[4] for s in samples])
    good = (pos <= args.position_tolerance) & (ang <= args.angle_tolerance)
    plain = np.array([s[0].startswith("grid") for s in samples])
    limit = choose_reprojection_limit(err, pos, ang, plain, args.position_tolerance, args.angle_tolerance)
    print(f"{len(samples)} detections ({sum(s[0].startswith('grid') for s in samples)} on the static grid, "
          f"{sum(s[0].startswith('teacher') for s in samples)} during teacher demonstrations); "
          f"{int(good.sum())} good (position <= {1000 * args.position_tolerance:.0f} mm, angle <= {args.angle_tolerance:g} deg), "
          f"{int((~good).sum())} bad")
    for case in sorted({s[0] for s in samples}):
        m = np.array([s[0] == case for s in samples])
        g = m & good
        print(f"  {case:26s}: good reprojection error {np.percentile(err[g], 50):.2f} / {np.percentile(err[g], 99):.2f} / "
              f"{err[g].max():.2f} px (median / 99 % / max), position error max {1000 * pos[g].max():.1f} mm; "
              + (f"bad {int((m & ~good).sum())}: reprojection error min {err[m & ~good].min():.2f} px, "
                 f"position error {1000 * pos[m & ~good].min():.0f}-{1000 * pos[m & ~good].max():.0f} mm"
                 if (m & ~good).any() else "no bad detections"))
    bad = ~good
    print(f"bad detections' reprojection errors (px): {np.round(np.sort(err[bad]), 2).tolist()}")
    print(f"LIMIT: {limit:.2f} px (1.5 x the largest good error in plain view): keeps "
          f"{int((good & plain & (err <= limit)).sum())}/{int((good & plain).sum())} good plain-view and "
          f"{int((good & ~plain & (err <= limit)).sum())}/{int((good & ~plain).sum())} good teacher-time detections; "
          f"drops {int((bad & (err > limit)).sum())}/{int(bad.sum())} bad ones (the {int((bad & (err <= limit)).sum())} "
          f"it keeps are off by up to {1000 * pos[bad & (err <= limit)].max() if (bad & (err <= limit)).any() else 0:.0f} mm)")
    n_good = int(good.sum())
    good_keys = {(s[5], s[1]) for s, ok in zip(samples, good) if ok}   # good as the lowest-error IPPE pose
    for kind, r in itertools.product(("bridge", "bridge+support"), RATIOS):
        got = by_detector.get((kind, r), [])
        g = [x for x in got if x[3] <= args.position_tolerance and x[4] <= args.angle_tolerance]
        b = sorted((round(1000 * x[3]), round(x[4])) for x in got if not (x[3] <= args.position_tolerance and x[4] <= args.angle_tolerance))
        lost = good_keys - {(x[5], x[1]) for x in g}
        print(f"{kind} detector ({DEFAULT_MAX_REPROJECTION_ERROR:g} px, ambiguity ratio {r:g}): reports {len(got)} of "
              f"{len(samples)}: {len(g)} good (largest error {1000 * max([x[3] for x in g], default=0):.1f} mm; false rejects "
              f"{len(lost)} of the {n_good} good), {len(b)} bad (false accepts; (mm, deg) off: {b})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
