#!/usr/bin/env python3
"""Writes ``teacher_phases.yaml`` (lfd_data.phases) beside each shipped bag that was recorded before
``lfd record`` kept the teacher's phases: the scripted teacher is seeded, so its step timeline is
regenerated exactly, with the teacher of the commit the bags were recorded with (bags/README.md),
from the bag's configuration and teacher seed. The bag's messages are not touched.

The timeline starts when the teacher's motion started: the first ``/lfd/active_arm`` message of the
bag (the bridge publishes it as it hands the motion to the simulator, stamped with the latest
joint state). It is checked against the recorded motion: the teacher's planned tool path at the
demonstration's time steps against the recorded (FK, smoothed) end-effector path; the file
records the RMS distance and the time shift that would fit best (0 when the start is right).
A bag whose RMS distance exceeds 5 mm is refused (the teacher or the seed would be wrong).

    tools/with-overlay .venv/bin/python bags/annotate_phases.py [BAG_ROOT]     # default: bags/
"""
from __future__ import annotations

import importlib
import importlib.util
import pathlib
import subprocess
import sys
import tempfile

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
# bag -> (configurations file, configuration number, variant, teacher seed); see bags/README.md
SHIPPED = {
    "pick_and_place/pp_01": (1, "", 1), "pick_and_place/pp_02": (2, "", 2), "pick_and_place/pp_03": (3, "", 3),
    "pick_and_place/pp_04": (4, "", 4), "pick_and_place/pp_05": (1, "fast", 5),
    "whiteboard/wb_01": (1, "", 11), "whiteboard/wb_02": (1, "", 12), "whiteboard/wb_03": (2, "", 13),
    "whiteboard/wb_04": (2, "", 14), "whiteboard/wb_05": (3, "", 15), "whiteboard/wb_06": (3, "", 16),
    "whiteboard/wb_07": (1, "over_head", 17),
}
# the teacher each set was recorded with (bags/README.md; the pick-and-place bags: the working tree
# of about 10:10 UTC on 2026-12-12, whose teacher is that of commit 8e46694 -- b61750c's gives a path
# 0.4-0.5 m off; the whiteboard bags: the teacher of commit 3218129)
TEACHER_COMMIT = {"pick_and_place": "8e46694", "whiteboard": "3218129"}
MAX_RMS_M = 0.005


def teacher_at(commit: str, tmp: pathlib.Path):
    """lfd_sim_bridge's teacher module as it was at ``commit`` (its kinematics and scene: today's)."""
    src = subprocess.run(["git", "-C", str(ROOT), "show", f"{commit}:lfd_sim_bridge/lfd_sim_bridge/teacher.py"],
                         check=True, capture_output=True, text=True).stdout
    path = tmp / f"teacher_{commit}.py"
    path.write_text(src)
    name = f"lfd_sim_bridge._teacher_{commit}"
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    module.__package__ = "lfd_sim_bridge"
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


def alignment(demo, motion, offset: float) -> dict:
    """RMS distance (m) of the teacher's planned tool path from the recorded one at ``offset``, and
    the offset in +-0.3 s (10 ms steps) that fits best."""
    pose = demo.ee_pose(motion.arm)

    def rms(off):
        tt = demo.times - off
        sel = (tt >= 0) & (tt <= motion.times[-1])
        p = np.stack([np.interp(tt[sel], motion.times, motion.poses[:, j]) for j in range(3)], axis=1)
        return float(np.sqrt(np.mean(np.sum((p - pose[sel, :3]) ** 2, axis=1))))

    shifts = np.round(np.arange(-0.3, 0.3001, 0.01), 3)
    errors = [rms(offset + s) for s in shifts]
    return {"rms_path_error_m": round(rms(offset), 5), "best_shift_s": float(shifts[int(np.argmin(errors))]),
            "rms_path_error_at_best_shift_m": round(min(errors), 5)}


def main() -> int:
    from lfd_data import bags
    from lfd_data.phases import phases_from_steps, save_phases
    from lfd_sim_bridge.scene import load_configurations, load_scene

    bag_root = pathlib.Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "bags"
    failed = 0
    with tempfile.TemporaryDirectory() as tmp:
        teachers = {task: teacher_at(c, pathlib.Path(tmp)) for task, c in TEACHER_COMMIT.items()}
        for rel, (k, variant, seed) in SHIPPED.items():
            bag = bag_root / rel
            demo = bags.read_demonstration(bag)
            scene_name, configs = load_configurations(str(bag.parent / "configurations.yaml"))
            scene = load_scene(scene_name).with_object_poses(configs[k - 1])
            motions = teachers[demo.task_name].scripted_demonstration(demo.task_name, scene, np.random.default_rng(seed),
                                                                      variant=variant)
            if len(motions) != 1:
                raise SystemExit(f"{rel}: the teacher made {len(motions)} motions; this script handles one")
            m = motions[0]
            first = min(t for _, t, _ in bags.iter_messages(bag, ["/lfd/active_arm"]))
            offset = (first - demo.start_ns) * 1e-9
            align = alignment(demo, m, offset)
            ok = align["rms_path_error_m"] <= MAX_RMS_M
            print(f"{rel}: teacher of {TEACHER_COMMIT[demo.task_name]}, configuration {k}, variant {variant or '-'}, "
                  f"seed {seed}: start {offset:.3f} s, path RMS {1000 * align['rms_path_error_m']:.1f} mm, best shift "
                  f"{align['best_shift_s']:+.2f} s{'' if ok else '  REFUSED'}")
            if not ok:
                failed += 1
                continue
            phases = phases_from_steps(
                demo.demo_id, demo.task_name, m.arm, m.steps, offset, variant=variant, teacher_seed=seed,
                source=(f"regenerated by bags/annotate_phases.py: the teacher of commit {TEACHER_COMMIT[demo.task_name]} "
                        f"on configuration {k} of configurations.yaml, seed {seed}; starting at the bag's first "
                        "/lfd/active_arm message"),
                alignment=align)
            save_phases(bag, phases)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
