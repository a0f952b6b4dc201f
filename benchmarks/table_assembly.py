"""The table-assembly task (thesis Ch. 5.4.1) in the simulated PR2: how often the nominal grasp
misses over leg angles and distances, and the scripted teacher's success over random
configurations of the three trial groups, with time per demonstration and sim speed.
Run: ``tools/with-overlay python benchmarks/table_assembly.py [--sweep] [--per-group N] [--seed S]``.

``--sweep``: the nominal grasp (``table_teacher`` variant ``nominal_grasp``: the straight-leg
demonstrations' grasp, wrist yaw following the leg by at most 30 deg, reaching only as far as the
arm goes) at the default leg position for leg yaws 0..90 deg, and for straight legs at growing
distances; ``--sweep-trials`` seeds each (the teacher's grasp offset and heights vary).

``--per-group N`` (default 20; ``--groups`` is the same option; 0: none): N random configurations
per trial group (``table_assembly.TRIAL_GROUPS``), each
demonstrated by the full teacher (a person: wrist turned to the leg, a far leg pulled closer
first), and in the difficult-angle and far-away groups also the nominal grasp followed by the
correction from the state it left (re-grasp / pull closer; ``--modes teacher`` leaves these out).
The judge's verdict from ground truth, sim seconds per demonstration, wall seconds, and sim time /
wall time (with the machine's load average at the start and end: wall times of a loaded machine
are inflated). ``--deadline HH:MM`` (UTC) stops starting new configurations after that time.
Results are printed and written as JSON to ``--out`` (default /tmp/lfd_bench_table_assembly.json).
"""
from __future__ import annotations

import argparse
import datetime
import json
import os
import pathlib
import time

import numpy as np

from lfd_sim_bridge import table_assembly as ta
from lfd_sim_bridge.scene import load_scene
from lfd_sim_bridge.sim import Pr2Sim
from lfd_sim_bridge.table_teacher import run_in_sim, table_assembly_motions
from lfd_sim_bridge.teacher import TeacherError


def nominal_grasp_holds(sim, seed) -> tuple[bool, str]:
    run_in_sim(sim, table_assembly_motions(sim, seed, variant="nominal_grasp"), settle=0.3)
    held = sim.held_object(0) == ta.LEG_ID or sim.held_object(1) == ta.LEG_ID
    return held, "" if held else (sim.last_grasp_miss[0] or sim.last_grasp_miss[1] or "closed on nothing")


def trial(sim, seed, correction: bool) -> dict:
    t_sim, t_wall = sim.time, time.perf_counter()
    err = ""
    try:
        if correction:
            run_in_sim(sim, table_assembly_motions(sim, seed + 5000, variant="nominal_grasp"), settle=0.3)
        run_in_sim(sim, table_assembly_motions(sim, seed, from_current_state=correction))
    except TeacherError as exc:
        err = str(exc)
    v = ta.judge(sim, err)
    return {"success": v.success, "reason": v.reason.split(":")[0], "detail": str(v),
            "sim_s": sim.time - t_sim, "wall_s": time.perf_counter() - t_wall}


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sweep", action="store_true")
    ap.add_argument("--sweep-trials", type=int, default=2)
    ap.add_argument("--per-group", "--groups", dest="per_group", type=int, default=20,
                    help="random configurations per trial group (0: no group trials)")
    ap.add_argument("--modes", default="teacher,nominal+correction",
                    help="teacher and/or nominal+correction (the latter in the difficult-angle and far-away groups)")
    ap.add_argument("--deadline", default="", help="HH:MM UTC: start no configuration after this")
    ap.add_argument("--only", default="", help="comma-separated groups (default all)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=pathlib.Path, default=pathlib.Path("/tmp/lfd_bench_table_assembly.json"))
    args = ap.parse_args()
    scene = load_scene("table_assembly")
    if args.per_group < 0:
        ap.error("--per-group must be >= 0")
    modes = [m for m in args.modes.split(",") if m]
    if not modes or any(m not in ("teacher", "nominal+correction") for m in modes):
        ap.error(f"--modes {args.modes!r}: give teacher and/or nominal+correction")
    deadline = None
    if args.deadline:
        hh, mm = (int(v) for v in args.deadline.split(":"))
        now = datetime.datetime.now(datetime.timezone.utc)
        deadline = now.replace(hour=hh, minute=mm, second=0, microsecond=0)
    results: dict = {"seed": args.seed, "per_group": args.per_group, "modes": modes,
                     "load_start": os.getloadavg(), "started_utc": time.strftime("%H:%M:%S", time.gmtime())}
    args.out.parent.mkdir(parents=True, exist_ok=True)

    def save():
        tmp = args.out.with_suffix(".tmp")
        tmp.write_text(json.dumps(results, indent=1))
        tmp.replace(args.out)

    if args.sweep:
        leg0 = scene.object(ta.LEG_ID).pose
        rows = []
        for kind, values in (("yaw_deg", [0, 15, 30, 40, 45, 50, 60, 75, 90]), ("x_m", [0.60, 0.70, 0.74, 0.77, 0.80, 0.83])):
            for val in values:
                ok = 0
                reasons = []
                for k in range(args.sweep_trials):
                    x, yaw = (float(leg0[0]), float(val)) if kind == "yaw_deg" else (float(val), 0.0)
                    cfg = {ta.LEG_ID: ta.leg_pose_spec(x, float(leg0[1]), yaw)}
                    with Pr2Sim(scene.with_object_poses(cfg), seed=args.seed + k) as sim:
                        held, why = nominal_grasp_holds(sim, args.seed + 100 * k + 7)
                    ok += held
                    reasons.append(why)
                rows.append({kind: val, "holds": ok, "trials": args.sweep_trials, "misses": [r for r in reasons if r]})
                print(f"nominal grasp, leg {kind} {val}: holds {ok}/{args.sweep_trials}  {sorted(set(r for r in reasons if r))}",
                      flush=True)
                results["sweep"] = rows
                save()

    if args.per_group:
        rng = np.random.default_rng(args.seed)
        groups = [g for g in ta.TRIAL_GROUPS if not args.only or g in args.only.split(",")]
        results.setdefault("groups", {})
        for k in range(args.per_group):       # the groups interleaved, so a partial run covers all
            if deadline is not None and datetime.datetime.now(datetime.timezone.utc) >= deadline:
                print(f"deadline {args.deadline} UTC: stopped after {k} configurations per group", flush=True)
                results["stopped_at_deadline_after"] = k
                break
            for group in groups:
                out = results["groups"].setdefault(group, [])
                cfg = ta.random_configuration(group, rng)      # drawn whatever the modes, so configurations match
                for mode in [m for m in modes if m == "teacher" or group != "straight"]:
                    with Pr2Sim(scene.with_object_poses(cfg), seed=args.seed + k) as sim:
                        r = trial(sim, args.seed + k, mode != "teacher")
                    r.update(mode=mode, configuration=cfg)
                    out.append(r)
                    print(f"{group:16s} {k:2d} {mode:19s} {r['detail']}  {r['sim_s']:.1f} s sim, {r['wall_s']:.1f} s wall",
                          flush=True)
                    save()
        summary = {}
        for group, out in results["groups"].items():
            for mode in ("teacher", "nominal+correction"):
                rs = [r for r in out if r["mode"] == mode]
                if not rs:
                    continue
                ok = sum(r["success"] for r in rs)
                sims = np.array([r["sim_s"] for r in rs])
                good = np.array([r["sim_s"] for r in rs if r["success"]])
                wall = sum(r["wall_s"] for r in rs)
                summary[f"{group}/{mode}"] = {
                    "success": ok, "trials": len(rs), "sim_s_mean": float(sims.mean()),
                    "sim_s_successful": [float(good.min()), float(good.max())] if len(good) else None,
                    "wall_s_mean": wall / len(rs), "sim_per_wall": float(sims.sum() / wall),
                    "failures": sorted(r["reason"] for r in rs if not r["success"])}
                g = summary[f"{group}/{mode}"]
                print(f"{group:16s} {mode:19s} success {ok}/{len(rs)}; {g['sim_s_mean']:.1f} s sim per demonstration"
                      f"{' (successful: %.0f-%.0f s)' % tuple(g['sim_s_successful']) if len(good) else ''}, "
                      f"{g['wall_s_mean']:.1f} s wall; sim/wall {g['sim_per_wall']:.2f}; failures: {g['failures']}")
        results["summary"] = summary
    results["load_end"] = os.getloadavg()
    results["ended_utc"] = time.strftime("%H:%M:%S", time.gmtime())
    print(f"load average (1, 5, 15 min): start {np.round(results['load_start'], 1).tolist()}, "
          f"end {np.round(results['load_end'], 1).tolist()}")
    save()
    print(f"results: {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
