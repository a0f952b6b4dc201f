#!/usr/bin/env bash
# Regenerates the shipped demonstration bags with the simulated PR2 and its scripted teacher
# (object poses from ArUco detection of the head camera's images). Bags are never overwritten:
# move the old ones away first, or give another output folder: bags/regenerate.sh /tmp/newbags
# Takes about 8 minutes on 2 cores. Each bag gets its teacher_phases.yaml (scoring only).
set -euo pipefail
cd "$(dirname "$0")/.."
LFD=.venv/bin/lfd
OUT="${1:-bags}"
# Pick and place (thesis Fig. 4.1): 4 configurations, then configuration 1 again at higher speed.
$LFD record --task pick_and_place --configurations bags/pick_and_place/configurations.yaml \
    --out "$OUT/pick_and_place" --prefix pp --seed 1
$LFD record --task pick_and_place --configurations bags/pick_and_place/configurations.yaml --select 1 \
    --variant fast --out "$OUT/pick_and_place" --prefix pp --index-start 5 --seed 1
# Whiteboard survey (thesis Ch. 4.5.3): 2 demonstrations in each of 3 configurations, plus one of
# the different task that shares its first skills (lift the marker over the head).
$LFD record --task whiteboard --configurations bags/whiteboard/configurations.yaml --repeat 2 \
    --out "$OUT/whiteboard" --prefix wb --seed 11
$LFD record --task whiteboard --configurations bags/whiteboard/configurations.yaml --select 1 \
    --variant over_head --out "$OUT/whiteboard" --prefix wb --index-start 7 --seed 11
# The second pick-and-place set (other configurations in the same region; issue 11).
$LFD record --task pick_and_place --configurations bags/pick_and_place_b/configurations.yaml \
    --out "$OUT/pick_and_place_b" --prefix pp_b --seed 21
$LFD record --task pick_and_place --configurations bags/pick_and_place_b/configurations.yaml --select 1 \
    --variant fast --out "$OUT/pick_and_place_b" --prefix pp_b --index-start 5 --seed 21
# Table assembly (thesis Ch. 5.4.1; lfd_sim_bridge.table_teacher): 8 demonstrations in the
# "straight" configurations 1-8, then the two corrections: the nominal grasp misses the leg at a
# difficult angle (configuration 9) / ends short of a leg too far away (10), and the correction from
# the state it left; both in one recording (is_correction; thesis Ch. 5.3.4: the robot records from
# the beginning of execution). Ground-truth fiducials (see
# bags/README.md).
$LFD record --task table_assembly --configurations bags/table_assembly/configurations.yaml --select 1,2,3,4,5,6,7,8 \
    --ground-truth-fiducials --raw-joint-state-hz 10 --out "$OUT/table_assembly" --prefix ta --seed 31
$LFD record --task table_assembly --configurations bags/table_assembly/configurations.yaml --select 9 \
    --correction-after nominal_grasp --ground-truth-fiducials --raw-joint-state-hz 10 \
    --out "$OUT/table_assembly_corrections" --prefix ta_corr --seed 90
$LFD record --task table_assembly --configurations bags/table_assembly/configurations.yaml --select 10 \
    --correction-after nominal_grasp --ground-truth-fiducials --raw-joint-state-hz 10 \
    --out "$OUT/table_assembly_corrections" --prefix ta_corr --index-start 2 --seed 100
$LFD bag check "$OUT/pick_and_place" "$OUT/whiteboard" "$OUT/table_assembly" "$OUT/table_assembly_corrections" "$OUT/pick_and_place_b"
