"""The screwing of a learned table-assembly model, demonstration by demonstration (issue 13): what
the thesis' replay rules (Ch. 5.3.3) make of it, checked leave-one-demonstration-out on the model's
own exemplars, without the simulator (seconds).

When the segmentation splits the screwing into a *turn* node (a half turn of the hand, its goal in
the tabletop's frame) and a *pause* node between turns, the replay loops turn -> pause -> turn and
three things decide whether the leg ends tight:

1. **Which turn exemplar is chosen** (nearest first observation, Ch. 5.3.3): for every turn
   exemplar of a held-out demonstration, the exemplar the rule picks among the other
   demonstrations': how often it is the same turn of the screwing (0 = the first half turn), and
   the goal height above the tabletop that comes with it (the hand follows the thread down 1.5 mm a
   half turn, so a goal from another turn pulls the hand up or pushes it down).
2. **Which way the hand turns**: the goal's orientation (tabletop frame) against the held-out
   exemplar's start, about the tabletop's vertical: a demonstrated half turn is ~180 deg, so a goal
   of another demonstration lands either side of 180 deg and the plan turns clockwise (screwing in)
   or counter-clockwise (out) depending on the grasp's yaw in each demonstration, if it takes the
   shortest way (the DMPs' goal chart; since the twist chart serves every rotation over a quarter
   turn, ``lfd_executive.dmp.MULTI_TURN_ANGLE``, a half turn's DMP keeps the demonstrated direction:
   the figure printed is what the shortest way would do).
3. **When the loop ends**: the pause node's transition classifier C_k (final observations labelled
   with the next node, Ch. 5.3.2) on the held-out demonstration's pauses: does it say "turn again"
   while the screw is not yet tight and "stop" after the last turn?

Nodes: ``--turn`` / ``--pause`` name them; by default the turn node(s) are the right-arm nodes
whose exemplars are mostly in the tabletop frame and that an FSA edge joins both ways with one
pause node (the loop). Without such a loop (the screwing one long segment) it says so.

Run: ``tools/with-overlay .venv/bin/python benchmarks/table_assembly_screw_loop.py MODEL_DIR [--json FILE]``.
"""
from __future__ import annotations

import argparse
import json
import sys
from collections import Counter, defaultdict

import numpy as np

from lfd_data.geometry import pose_compose, pose_inverse, quat_to_matrix
from lfd_fsa.classifiers import NearestNeighborClassifier
from lfd_fsa.sequencing import MIN_EXEMPLAR_LENGTH


def find_loop(fsa) -> tuple[list[str], str] | None:
    """(turn nodes, pause node) of the screwing loop, or None (see the module doc)."""
    edges = fsa.edges()
    best = None
    for (a, b), n in edges.items():
        if a in ("START", "END") or b in ("START", "END") or (b, a) not in edges:
            continue
        na, nb = fsa.node(a), fsa.node(b)
        if na.arm != 1 or nb.arm != 1:
            continue
        frames = Counter(e.coordinate_frame for e in fsa.exemplars_of(a))
        if frames.most_common(1)[0][0] != "tabletop":
            continue
        score = n + edges[(b, a)]
        if best is None or score > best[0]:
            best = (score, a, b)
    if best is None:
        return None
    _, turn, pause = best
    turns = sorted(n for n in fsa.nodes if (n, pause) in edges and (pause, n) in edges
                   and fsa.node(n).arm == 1 and fsa.node(n).motion_category == fsa.node(turn).motion_category)
    return turns, pause


def _in_top(demo, arm: int, t: int) -> np.ndarray:
    return pose_compose(pose_inverse(demo.object_pose("tabletop", t)), demo.ee_pose(arm)[t])


def _turn_deg(pose_a: np.ndarray, pose_b: np.ndarray) -> float:
    """Rotation from orientation a to b about the tabletop's vertical, deg in (-180, 180]; < 0 clockwise from above."""
    r = quat_to_matrix(pose_b[3:]) @ quat_to_matrix(pose_a[3:]).T
    return float(np.degrees(np.arctan2(r[1, 0], r[0, 0])))


def analyse(model, turn_nodes: list[str], pause: str) -> dict:
    fsa, ids = model.fsa_split, model.fsa_split.object_ids
    demos = {d.demo_id: d for d in model.demonstrations}
    turns = [e for n in turn_nodes for e in fsa.exemplars_of(n) if e.length >= MIN_EXEMPLAR_LENGTH]
    index = {}
    for d in {e.demo_id for e in turns}:
        for k, e in enumerate(sorted((e for e in turns if e.demo_id == d), key=lambda e: e.start)):
            index[e.key] = k
    picks = []
    for held in sorted({e.demo_id for e in turns}):
        train = [e for e in turns if e.demo_id != held]
        if not train:
            continue
        nn = NearestNeighborClassifier().fit(np.array([e.first_observation.feature_vector(ids) for e in train]),
                                             [str(i) for i in range(len(train))])
        for e in sorted((e for e in turns if e.demo_id == held), key=lambda e: e.start):
            c = train[nn.kneighbor(e.first_observation.feature_vector(ids))[0]]
            de, dc = demos[e.demo_id], demos[c.demo_id]
            start, goal = _in_top(de, e.arm, e.start), _in_top(dc, c.arm, c.end)
            picks.append({"held": held, "turn": index[e.key], "picked": c.demo_id, "picked_turn": index[c.key],
                          "demonstrated_deg": round(_turn_deg(start, _in_top(de, e.arm, e.end)), 1),
                          "commanded_deg": round(_turn_deg(start, goal), 1),
                          "goal_height_error_mm": round(1000 * float(goal[2] - _in_top(de, e.arm, e.end)[2]), 1)})
    cmd = np.array([p["commanded_deg"] for p in picks])
    demo_deg = np.array([p["demonstrated_deg"] for p in picks])
    half = np.abs(demo_deg) > 90          # the full half turns (not the short last one past tight)
    out = {"turn_nodes": turn_nodes, "pause_node": pause, "turn_exemplars": len(turns), "picks": picks,
           "same_turn": round(float(np.mean([p["turn"] == p["picked_turn"] for p in picks])), 3),
           "mean_turn_index_error": round(float(np.mean([abs(p["turn"] - p["picked_turn"]) for p in picks])), 2),
           "mean_abs_goal_height_error_mm": round(float(np.mean([abs(p["goal_height_error_mm"]) for p in picks])), 2),
           "half_turns": int(half.sum()),
           "half_turns_commanded_clockwise": round(float(np.mean(cmd[half] < 0)), 3) if half.any() else None,
           "half_turns_commanded_counter_clockwise": round(float(np.mean(cmd[half] > 0)), 3) if half.any() else None}
    ex = fsa.exemplars_of(pause)
    succ = sorted({e.next_node for e in ex})
    rows, ok = [], 0
    for held in sorted({e.demo_id for e in ex}):
        train = [e for e in ex if e.demo_id != held]
        if len({e.next_node for e in train}) < 1:
            continue
        nn = NearestNeighborClassifier().fit(np.array([e.final_observation.feature_vector(ids) for e in train]),
                                             [e.next_node for e in train])
        seq = sorted((e for e in ex if e.demo_id == held), key=lambda e: e.start)
        pred = [nn.predict(e.final_observation.feature_vector(ids))[0] for e in seq]
        ok += sum(p == e.next_node for p, e in zip(pred, seq))
        rows.append({"held": held, "true": [e.next_node for e in seq], "predicted": pred})
    stop_nodes = [s for s in succ if s not in turn_nodes]
    last_ok = sum(r["true"][-1] == r["predicted"][-1] for r in rows if r["true"] and r["true"][-1] in stop_nodes)
    early = sum(sum(p in stop_nodes for p in r["predicted"][:-1]) for r in rows)
    out.update({"pause_successors": succ, "pause_exemplars": len(ex), "pause_rows": rows,
                "pause_accuracy": f"{ok}/{len(ex)}",
                "loop_exit_found": f"{last_ok}/{sum(1 for r in rows if r['true'] and r['true'][-1] in stop_nodes)}",
                "stops_too_early": early})
    return out


def main(argv=None) -> int:
    from lfd_executive.task_model import TaskModel

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("model", help="a table-assembly model directory (lfd demo --task table_assembly: OUT/model)")
    ap.add_argument("--turn", default="", help="turn node(s), comma-separated (default: found from the FSA)")
    ap.add_argument("--pause", default="", help="pause node (default: found from the FSA)")
    ap.add_argument("--json", help="also write the result as JSON")
    a = ap.parse_args(argv)
    model = TaskModel.load(a.model)
    if a.turn and a.pause:
        turn, pause = a.turn.split(","), a.pause
    else:
        found = find_loop(model.fsa_split)
        if found is None:
            long = [(n, max(e.length for e in model.fsa_split.exemplars_of(n))) for n in model.fsa_split.nodes
                    if n not in ("START", "END") and model.fsa_split.node(n).arm == 1]
            print(f"{a.model}: no turn/pause loop in the FSA after splitting (the screwing is not a two-node cycle); "
                  f"longest right-arm exemplars: {sorted(long, key=lambda x: -x[1])[:3]}")
            return 0
        turn, pause = found
    r = analyse(model, turn, pause)
    print(f"{a.model}: turn node(s) {', '.join(turn)} ({r['turn_exemplars']} exemplars), pause node {pause} "
          f"-> {', '.join(r['pause_successors'])}")
    print(f"1. exemplar choice (nearest first observation), leave-one-demonstration-out: the same turn of the "
          f"screwing {r['same_turn']:.2f} of the time; mean turn-index error {r['mean_turn_index_error']:.2f}; "
          f"mean goal-height error {r['mean_abs_goal_height_error_mm']:.1f} mm (1.5 mm per half turn)")
    print(f"2. direction of the {r['half_turns']} half turns with the chosen goal: clockwise (in) "
          f"{r['half_turns_commanded_clockwise']}, counter-clockwise (out) {r['half_turns_commanded_counter_clockwise']}")
    print(f"3. pause node classifier, leave-one-demonstration-out: {r['pause_accuracy']} right; the loop's exit "
          f"after the last turn found in {r['loop_exit_found']} demonstrations; 'stop' before the last turn "
          f"{r['stops_too_early']} times")
    for row in r["pause_rows"]:
        print(f"   {row['held']}: " + " ".join(f"{t}->{p}" for t, p in zip(row["true"], row["predicted"])))
    if a.json:
        from lfd_data.atomic import write_json

        write_json(a.json, r)
    return 0


if __name__ == "__main__":
    sys.exit(main())
