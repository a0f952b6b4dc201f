"""Speed and accuracy figures of the simulated PR2 core (lfd_sim_bridge: sim, kinematics,
fiducials, teacher). Run: ``tools/with-overlay python benchmarks/bench_sim_core.py [--quick]``.

Prints: physics steps/s headless (idle and while following a trajectory) and the real-time factor
at 240 Hz; head-camera render and fiducial detection time per frame (and the frame rate they
allow); fiducial pose errors over random configurations; IK time per pose (single solves from
a perturbed seed, and per pose inside ik_trajectory); teacher planning time; the sim time / wall
time of executing a whole pick-and-place demonstration; the teacher's success rate over random
configurations of both scenes (red block on green; pen tip drawing inside the robot checkbox).
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from lfd_data.geometry import quat_angle
from lfd_sim_bridge.fiducials import FiducialDetector
from lfd_sim_bridge.kinematics import Pr2Kinematics
from lfd_sim_bridge.scene import load_scene
from lfd_sim_bridge.sim import Pr2Sim
from lfd_sim_bridge.teacher import scripted_demonstration


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="fewer repetitions")
    args = ap.parse_args()
    reps = 1 if args.quick else 3
    rng = np.random.default_rng(0)
    scene = load_scene("pick_and_place")
    sim = Pr2Sim(scene, physics_hz=240, seed=0)
    kin = Pr2Kinematics()

    # physics
    n = 2400
    t = time.perf_counter()
    sim.step(n)
    idle = n / (time.perf_counter() - t)
    m = scripted_demonstration("pick_and_place", sim, 0, kinematics=kin)[0]
    sim.set_trajectory(0, m.times, m.q, m.gripper)
    t = time.perf_counter()
    sim.step(n)
    moving = n / (time.perf_counter() - t)
    print(f"physics @240 Hz: idle {idle:,.0f} steps/s ({idle / 240:.1f}x real time), "
          f"following a trajectory {moving:,.0f} steps/s ({moving / 240:.1f}x real time)")

    # whole demonstration
    walls, sims = [], []
    for seed in range(reps):
        sim.reset()
        t = time.perf_counter()
        m = scripted_demonstration("pick_and_place", sim, seed, kinematics=kin)[0]
        t_plan = time.perf_counter() - t
        t = time.perf_counter()
        sim.execute(0, m.times, m.q, m.gripper)
        walls.append(time.perf_counter() - t)
        sims.append(m.duration)
        print(f"pick_and_place demo seed {seed}: plan {t_plan * 1000:.0f} ms ({len(m.times)} poses, "
              f"{t_plan / len(m.times) * 1e6:.0f} us/pose incl. IK), execute {m.duration:.1f} s sim in "
              f"{walls[-1]:.2f} s wall ({m.duration / walls[-1]:.1f}x real time)")

    # camera + fiducials
    sim.reset()
    rgb, K, cam = sim.render_head_camera()
    det = FiducialDetector.for_scene(scene, K)
    tr, td = [], []
    for _ in range(5 * reps):
        t = time.perf_counter()
        rgb, K, cam = sim.render_head_camera()
        tr.append(time.perf_counter() - t)
        t = time.perf_counter()
        det.detect(rgb, cam)
        td.append(time.perf_counter() - t)
    r, d = np.median(tr), np.median(td)
    print(f"head camera {scene.camera.width}x{scene.camera.height}: render {r * 1000:.0f} ms, detect "
          f"{d * 1000:.1f} ms per frame -> {1.0 / (r + d):.1f} Hz possible on one core")
    pos_err, rot_err, missed = [], [], 0
    for _ in range(10 * reps):
        cfg = {"red_block": {"position": [rng.uniform(0.5, 0.8), rng.uniform(0.15, 0.45)], "yaw_deg": rng.uniform(-45, 45)},
               "green_block": {"position": [rng.uniform(0.55, 0.8), rng.uniform(-0.1, 0.08)], "yaw_deg": rng.uniform(-45, 45)}}
        sim.reset(scene.with_object_poses(cfg))
        rgb, K, cam = sim.render_head_camera()
        gt = sim.object_poses()
        dets = {x.object_id: x for x in det.detect(rgb, cam)}
        missed += 2 - len(dets)
        for oid, x in dets.items():
            pos_err.append(np.linalg.norm(x.pose[:3] - gt[oid][:3]))
            rot_err.append(np.degrees(quat_angle(x.pose[3:], gt[oid][3:])))
    pe, re = np.array(pos_err) * 1000, np.array(rot_err)
    print(f"fiducial pose error over {len(pe)} detections (missed {missed}): position mean {pe.mean():.1f} mm, "
          f"max {pe.max():.1f} mm; rotation mean {re.mean():.2f} deg, max {re.max():.2f} deg")

    # IK
    lo, hi = kin.joint_limits(0)
    lo, hi = np.where(np.isinf(lo), -np.pi, lo), np.where(np.isinf(hi), np.pi, hi)
    qs = rng.uniform(lo, hi, size=(100 * reps, 7))
    targets = kin.fk(0, qs)
    seeds = np.clip(qs + rng.normal(0, 0.5, qs.shape), lo, hi)
    t = time.perf_counter()
    oks = [kin.ik(0, p, s).ok for p, s in zip(targets, seeds)]
    t_ik = (time.perf_counter() - t) / len(qs)
    m = scripted_demonstration("pick_and_place", scene, 0, kinematics=kin)[0]
    t = time.perf_counter()
    kin.ik_trajectory(0, m.poses, m.q[0])
    t_traj = (time.perf_counter() - t) / len(m.poses)
    t = time.perf_counter()
    kin.fk(0, m.q)
    t_fk = (time.perf_counter() - t) / len(m.q)
    sweep(kin, rng, 4 * reps)
    print(f"IK: {t_ik * 1000:.2f} ms per pose from a perturbed seed ({np.mean(oks) * 100:.0f} % within 5 mm / 2 deg); "
          f"{t_traj * 1e6:.0f} us per pose in ik_trajectory; FK {t_fk * 1e6:.0f} us per configuration")
    sim.close()
    return 0


def sweep(kin, rng, n) -> None:
    from lfd_data.geometry import quat_to_matrix
    scene = load_scene("pick_and_place")
    sim = Pr2Sim(scene)
    ok = 0
    for i in range(n):
        while True:
            r = [rng.uniform(0.5, 0.8), rng.uniform(0.1, 0.45)]
            g = [rng.uniform(0.55, 0.78), rng.uniform(-0.1, 0.2)]
            if np.hypot(r[0] - g[0], r[1] - g[1]) > 0.12:
                break
        sim.reset(scene.with_object_poses({"red_block": {"position": r, "yaw_deg": rng.uniform(-90, 90)},
                                           "green_block": {"position": g, "yaw_deg": rng.uniform(-90, 90)}}))
        m = scripted_demonstration("pick_and_place", sim, i, variant="fast" if i % 4 == 3 else "", kinematics=kin)[0]
        sim.execute(0, m.times, m.q, m.gripper)
        sim.step(120)
        op = sim.object_poses()
        red, green = op["red_block"], op["green_block"]
        ok += np.linalg.norm(red[:2] - green[:2]) < 0.02 and abs(red[2] - green[2] - 0.0525) < 0.006
    print(f"teacher pick_and_place: red block on green in {ok}/{n} random configurations")
    sim.close()
    scene = load_scene("whiteboard")
    sim = Pr2Sim(scene)
    ok = 0
    for i in range(n):
        sim.reset(scene.with_object_poses({
            "whiteboard": {"position": [rng.uniform(0.66, 0.76), rng.uniform(-0.08, 0.08)], "yaw_deg": rng.uniform(-15, 15)},
            "marker_holder": {"position": [rng.uniform(0.5, 0.62), rng.uniform(0.3, 0.42)], "yaw_deg": rng.uniform(-30, 30)}}))
        box = sim.object_poses()["checkbox_robot"]
        m = scripted_demonstration("whiteboard", sim, i, kinematics=kin)[0]
        draw = [s for s in m.steps if s[0] == "draw_x"][0]
        t0, touches = sim.time, []

        def on_step(s):
            if draw[1] <= s.time - t0 <= draw[2]:
                p = s.object_poses()["marker"]
                tip = p[:3] - quat_to_matrix(p[3:])[:, 2] * 0.075
                if tip[2] - box[2] - 0.001 < 0.006:
                    touches.append(tip[:2] - box[:2])

        sim.execute(0, m.times, m.q, m.gripper, on_step=on_step)
        t = np.array(touches)
        ok += len(t) > 100 and np.max(np.abs(t)) < 0.02
    print(f"teacher whiteboard: X drawn inside the robot checkbox in {ok}/{n} random configurations")
    sim.close()


if __name__ == "__main__":
    raise SystemExit(main())
