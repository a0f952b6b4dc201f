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

``--table``: the table-assembly scene instead (issue 12: the tabletop's 6 cm marker on its top, the
leg's 3 cm marker on its side): a static grid of leg poses over the positions and angles of the
three trial groups (:data:`lfd_sim_bridge.table_assembly.TRIAL_GROUPS`: straight, far away,
difficult angle; both signs of the angle) and of tabletop poses over its range, then frames at
5 Hz during the table teacher (the demonstration of configuration 1 and the two corrections, each
after its failed nominal grasp, of bags/table_assembly/configurations.yaml, seeds as the bags':
leg carried upright over the hole, the screw search, the switch of arms, the screwing with the
leg's marker turning away). Per object and per group / teacher step: how often the bridge's
detector (0.7 px, ambiguity ratio 3, support constraint) reports the object, its position and
angle errors (median / 95 % / max), false rejects and false accepts; the marker's viewing angle
from ground truth says why a marker was not seen; and the limit the table's own plain-view
detections would give against the one chosen for the other scenes.

    tools/with-overlay python benchmarks/bench_fiducial_limit.py --table [--quick]
"""
from __future__ import annotations

import argparse
import itertools
from pathlib import Path

import numpy as np

from lfd_data.geometry import pose_compose, pose_inverse, quat_angle, quat_to_matrix
from lfd_sim_bridge.fiducials import DEFAULT_MAX_REPROJECTION_ERROR, FiducialDetector, choose_reprojection_limit
from lfd_sim_bridge.scene import SceneError, check_configuration, load_configurations, load_scene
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
    if scene.name == "table_assembly":   # the prior before the table scene: every object's z up (the lying leg's is not)
        dets[("bridge+support", "z prior")] = FiducialDetector.for_scene(
            scene, K, max_reprojection_error=DEFAULT_MAX_REPROJECTION_ERROR, rest_up={})
    return dets


def measure(sim, dets, samples, case, frames=None, phase="") -> None:
    """Render one head-camera frame; every detector's accepted detections go into
    ``samples[detector]`` as (case, object, reprojection error px, position error m, angle error
    deg, frame, phase, support correction m). With ``frames`` (a list), also what ground truth says
    of each marker in that frame (:func:`marker_view`)."""
    rgb, K, cam = sim.render_head_camera()
    gt = sim.object_poses()
    torso = sim.torso_pose_world()
    frame = next(FRAMES)
    any_det = next(iter(dets.values()))
    decoded = list(zip(*any_det.detect_markers(rgb)))      # decoding is the same for every detector
    for name, det in dets.items():
        support = torso if name[0] == "bridge+support" else None
        for corners, mid in decoded:
            d, accepted = det.estimate(corners, mid, cam, support)
            if accepted and d.object_id in gt:
                pos = float(np.linalg.norm(d.pose[:3] - gt[d.object_id][:3]))
                ang = float(np.degrees(quat_angle(d.pose[3:], gt[d.object_id][3:])))
                samples.setdefault(name, []).append((case, d.object_id, d.reprojection_error, pos, ang, frame, phase,
                                                     d.support_correction))
    if frames is not None:
        seen = {any_det.objects[m][0] for _, m in decoded if m in any_det.objects}
        for mid, (oid, offset) in any_det.objects.items():
            if oid in gt:
                frames.append((frame, case, phase, oid, oid in seen, *marker_view(gt[oid], offset, cam, K, rgb.shape)))


def marker_view(obj_t, offset, cam_t, K, shape) -> tuple[float, bool, float]:
    """Ground truth of one marker in one frame: (angle between its face normal and the direction
    to the camera, deg; its centre inside the image; the leg's tilt from lying, deg: 90 = upright)."""
    m = pose_compose(np.asarray(obj_t, float), offset)
    to_cam = np.asarray(cam_t[:3], float) - m[:3]
    normal = quat_to_matrix(m[3:])[:, 2]
    view = float(np.degrees(np.arccos(np.clip(normal @ to_cam / np.linalg.norm(to_cam), -1, 1))))
    c = pose_compose(pose_inverse(np.asarray(cam_t, float)), m)[:3]
    inside = bool(c[2] > 0 and 0 <= K[0, 0] * c[0] / c[2] + K[0, 2] < shape[1] and 0 <= K[1, 1] * c[1] / c[2] + K[1, 2] < shape[0])
    axis = quat_to_matrix(np.asarray(obj_t, float)[3:])[:, 2]
    return view, inside, float(np.degrees(np.arcsin(min(1.0, abs(axis[2])))))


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


TABLE_CONFIGURATIONS = Path(__file__).resolve().parents[1] / "bags" / "table_assembly" / "configurations.yaml"
# (configuration number, teacher seed, seed of the failed nominal grasp before a correction or None),
# as bags/README.md records them: ta_01, ta_corr_01 (difficult angle), ta_corr_02 (far away)
TABLE_RUNS = ((1, 31, None), (9, 90, 1090), (10, 101, 1100))


def table_grid(n: int, samples, frames) -> None:
    """Static frames of the table scene: the leg over each trial group's positions and angles
    (the tabletop at its default pose, both signs of the angle as random_configuration draws
    them), then the tabletop over its range (the leg at its default pose)."""
    from lfd_sim_bridge import table_assembly as ta

    scene = load_scene("table_assembly")
    sim = Pr2Sim(scene, seed=0)
    dets = detectors(scene, sim)
    top0 = scene.object(ta.TABLETOP_ID).pose
    top_spec = {"position": [float(top0[0]), float(top0[1])], "yaw_deg": 0.0}

    def frame(config, case):
        try:
            configured = check_configuration(scene.with_object_poses(config))
        except SceneError:
            return
        sim.reset(configured)
        sim.step(24)
        for det in dets.values():
            det.reset()
        measure(sim, dets, samples, case, frames)

    for group, g in ta.TRIAL_GROUPS.items():
        yaws = np.linspace(*g["yaw_deg"], n)
        yaws = yaws if group == "far_away" else np.concatenate([yaws, -yaws])
        for x, y, yaw in itertools.product(np.linspace(*g["x"], n), np.linspace(*g["y"], max(2, n - 1)), yaws):
            if ta._overlap((x, y), yaw, top_spec["position"], 0.0):
                continue
            frame({ta.LEG_ID: ta.leg_pose_spec(x, y, yaw), ta.TABLETOP_ID: top_spec}, f"grid table {group}")
    r = ta.TABLETOP_RANGE
    for x, y, yaw in itertools.product(np.linspace(*r["x"], 3), np.linspace(*r["y"], 3), np.linspace(*r["yaw_deg"], 3)):
        frame({ta.TABLETOP_ID: {"position": [x, y], "yaw_deg": yaw}}, "grid table tabletop")
    sim.close()


def table_teacher(runs, samples, frames) -> None:
    """Frames at 5 Hz while the table teacher runs in-process (as run_in_sim executes it, each
    motion planned after the previous one ended), labelled with the teacher's step."""
    from lfd_sim_bridge import table_assembly as ta
    from lfd_sim_bridge.table_teacher import table_assembly_motions

    _, configurations = load_configurations(TABLE_CONFIGURATIONS)
    scene = load_scene("table_assembly")
    sim = Pr2Sim(scene, seed=0)
    dets = detectors(scene, sim)
    for number, seed, attempt in runs:
        sim.reset(check_configuration(scene.with_object_poses(configurations[number - 1])))
        sim.step(24)
        for det in dets.values():
            det.reset()
        count = [0]
        case = f"teacher table {number}" + (" (correction)" if attempt is not None else "")
        passes = ([(attempt, dict(variant="nominal_grasp"))] if attempt is not None else []) + \
                 [(seed, dict(from_current_state=attempt is not None))]
        for s, kw in passes:
            for m in table_assembly_motions(sim, s, **kw):
                t0 = sim.time

                def on_step(sm, m=m, t0=t0):
                    count[0] += 1
                    if count[0] % 48 == 0:   # 5 Hz at 240 Hz physics, as the bridge renders
                        t = sm.time - t0 + float(m.times[0])
                        phase = next((nm for nm, a, b in m.steps if a - 1e-9 <= t <= b + 1e-9), m.steps[-1][0] if m.steps else "")
                        if kw.get("variant"):
                            phase = "attempt " + phase
                        measure(sm, dets, samples, case, frames, phase)

                sim.execute(m.arm, m.times - m.times[0], m.q, m.gripper, on_step=on_step)
        sim.step(240)
        print(f"{case}: teacher seed {seed}{f' after the attempt {attempt}' if attempt else ''}: {ta.judge(sim)}", flush=True)
    sim.close()


def _stats(x) -> str:
    x = np.asarray(x, float)
    if not len(x):
        return "-"
    return f"{np.median(x):.1f} / {np.percentile(x, 95):.1f} / {x.max():.1f}"


def table_report(by_detector: dict, frames: list, pos_tol: float, ang_tol: float) -> None:
    """What the bridge's detector (its limit, ambiguity ratio 3, support constraint) reports of
    the table's objects, per object and per group / teacher step, against ground truth."""
    allk = by_detector["all"]
    bridge = by_detector.get(("bridge+support", 3.0), [])
    ok = lambda x: x[3] <= pos_tol and x[4] <= ang_tol
    all_by = {(x[5], x[1]): x for x in allk}
    br_by = {(x[5], x[1]): x for x in bridge}
    plain = [x for x in allk if x[0].startswith("grid")]
    for oid in sorted({f[3] for f in frames}):
        good_plain = [x[2] for x in plain if x[1] == oid and ok(x)]
        bad_plain = [x for x in plain if x[1] == oid and not ok(x)]
        print(f"{oid}: plain view (grid) {len(good_plain)} good, reprojection error max {max(good_plain, default=np.nan):.2f} px "
              f"(the limit {DEFAULT_MAX_REPROJECTION_ERROR:g} px, chosen for the other scenes as 1.5 x their max 0.46 px; "
              f"from the table's own plain view it would be {1.5 * max(good_plain, default=np.nan):.2f} px); "
              f"{len(bad_plain)} bad in plain view: {[(round(1000 * x[3]), round(x[4]), round(x[2], 2)) for x in bad_plain]}")
    print(f"bridge detector ({DEFAULT_MAX_REPROJECTION_ERROR:g} px, ambiguity ratio 3, support constraint), per case / step "
          f"and object: frames | in image & facing the camera (< 80 deg) | decoded | reported | position error mm, "
          f"angle error deg (median / 95 % / max) | false rejects (good lowest-error pose dropped) | false accepts (mm, deg)")
    groups: dict = {}
    for f in frames:
        key = (f[1] if f[1].startswith("grid") else f"{f[1]}: {f[2]}", f[3])
        groups.setdefault(key, []).append(f)
    for (case, oid), fs in sorted(groups.items(), key=lambda kv: (kv[0][0].split(":")[0], kv[0][1], kv[1][0][0])):
        keys = [(f[0], oid) for f in fs]
        visible = sum(1 for f in fs if f[6] and f[5] < 80)
        decoded = sum(1 for f in fs if f[4])
        rep = [br_by[k] for k in keys if k in br_by]
        fr = [k for k in keys if k in all_by and ok(all_by[k]) and not (k in br_by and ok(br_by[k]))]
        fa = [(round(1000 * x[3]), round(x[4])) for x in rep if not ok(x)]
        tilt = np.median([f[7] for f in fs]) if oid == "leg" else None
        view = np.median([f[5] for f in fs])
        print(f"  {case:46s} {oid:8s} {len(fs):4d} | {visible:4d} | {decoded:4d} | {len(rep):4d} ({100 * len(rep) / len(fs):3.0f} %) | "
              f"{_stats([1000 * x[3] for x in rep]):>17s} mm, {_stats([x[4] for x in rep]):>15s} deg | FR {len(fr)} | "
              f"FA {len(fa)} {fa if fa else ''} | view {view:.0f} deg" + (f", leg tilt {tilt:.0f} deg" if tilt is not None else ""))
    zp = by_detector.get(("bridge+support", "z prior"), [])
    for case in ("grid", "teacher"):
        fa = [(x[0].split()[-1] if case == "grid" else x[6], round(1000 * x[3]), round(x[4]))
              for x in zp if x[0].startswith(case) and x[1] == "leg" and not ok(x)]
        print(f"with the object's z as the prior of every object (before this change), {case}: the leg reported "
              f"{sum(1 for x in zp if x[0].startswith(case) and x[1] == 'leg')} times, {len(fa)} false accepts (group or step, mm, deg): {fa}")
    nosup = {(x[5], x[1]): x for x in by_detector.get(("bridge", 3.0), [])}
    for oid in sorted({x[1] for x in bridge}):
        for where in ("grid", "teacher"):
            both = [(br_by[k], nosup[k]) for k in br_by if k[1] == oid and k in nosup and br_by[k][0].startswith(where)]
            if both:
                moved_k = [(a, b) for a, b in both if a[7] > 0]
                print(f"{oid} {where}: the support constraint moved {len(moved_k)} of {len(both)} detections "
                      f"(by {_stats([1000 * a[7] for a, _ in moved_k])} mm); position error of those without / with it "
                      f"{_stats([1000 * b[3] for _, b in moved_k])} / {_stats([1000 * a[3] for a, _ in moved_k])} mm "
                      f"(median / 95 % / max); steps {sorted({a[6] or a[0].split()[-1] for a, _ in moved_k})}")
    moved = [x for x in bridge if x[7] > 0]
    print(f"support constraint: moved {len(moved)} of {len(bridge)} reported detections, by "
          f"{_stats([1000 * x[7] for x in moved])} mm (median / 95 % / max); of them "
          f"{sum(1 for x in moved if x[1] == 'leg')} of the leg, {sum(1 for x in moved if x[1] == 'leg' and 'teacher' in x[0])} "
          f"during the teacher")


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--position-tolerance", type=float, default=0.010, help="m")
    ap.add_argument("--angle-tolerance", type=float, default=5.0, help="deg")
    ap.add_argument("--table", action="store_true", help="the table_assembly scene (issue 12) instead of the other two")
    args = ap.parse_args()
    by_detector: dict = {}   # detector name -> [(case, object, reprojection error, position error, angle error, frame, ...)]
    samples = by_detector
    n = 3 if args.quick else 5
    if args.table:
        frames: list = []
        table_grid(3 if args.quick else 4, samples, frames)
        table_teacher(TABLE_RUNS[:1] if args.quick else TABLE_RUNS, samples, frames)
        table_report(by_detector, frames, args.position_tolerance, args.angle_tolerance)
    else:
        other_scenes(n, args.quick, samples)
    return limit_report(by_detector, args.position_tolerance, args.angle_tolerance)


def other_scenes(n: int, quick: bool, samples) -> None:
    grid("pick_and_place", np.linspace(0.48, 0.85, n), np.linspace(-0.2, 0.4, n + 1), (-30.0, 0.0, 30.0), samples)
    # the configuration region of issue 14 (green block at (0.61, 0.08), red at (0.63, 0.23), yaw 15 deg)
    grid("pick_and_place", (0.59, 0.61, 0.63), (0.06, 0.08, 0.10, 0.21, 0.23, 0.25), (10.0, 15.0, 20.0), samples)
    grid("whiteboard", np.linspace(0.48, 0.8, n), np.linspace(-0.15, 0.4, n), (-20.0, 0.0, 20.0), samples)
    teacher("pick_and_place", range(1 if quick else 3), samples)
    teacher("whiteboard", range(1 if quick else 2), samples)


def limit_report(by_detector: dict, position_tolerance: float, angle_tolerance: float) -> int:
    """The limit chosen from these detections, what it keeps and drops, and the bridge's detector
    at each ambiguity ratio without and with the support constraint."""
    args = argparse.Namespace(position_tolerance=position_tolerance, angle_tolerance=angle_tolerance)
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
        print(f"  {case:26s}: " + (f"good reprojection error {np.percentile(err[g], 50):.2f} / {np.percentile(err[g], 99):.2f} / "
              f"{err[g].max():.2f} px (median / 99 % / max), position error max {1000 * pos[g].max():.1f} mm; "
              if g.any() else "no good detections; ")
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
