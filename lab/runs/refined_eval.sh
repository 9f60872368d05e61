#!/bin/bash
# Issue 39, third sitting: the refined policies of configs/*_refined.json, the final round
# (declared before any evaluation: no choice among rounds), on the selection-free sets:
# the repository's sets (three-45, eight-15, single-15) and fresh seeds never used for any
# choice (three-90:45-89, eight-30:15-29, single-30:15-29), float64 IBPM as gustctrl
# evaluate, against the best classical controller of each task (controllers/baselines.json,
# best_for), which is rerun on the fresh sets in the same call.
# Usage: lab/runs/refined_eval.sh quarter_three|mid_three|quarter_single|quarter_eight POLICY.pt OUTDIR
set -e
task=$1; pol=$2; out=$3
mkdir -p "$out"
B=lab/runs/classical_baselines
MID_KT="pid:kp=32.35064822786476,ki=1924.8554025343649,kd=1.9997567895534982,tf=0.03,kt=33.333333333333336,cl_ref=0,dt_control=0.03,bumpless=true"
MID_TUNED="pid:kp=32.35064822786476,ki=1924.8554025343649,kd=1.9997567895534982,tf=0.03,kt=31.024905346134517,cl_ref=0,dt_control=0.03,bumpless=true"
E() { OMP_NUM_THREADS=1 .venv/bin/gustctrl evaluate --plant ibpm --workers 1 --no-progress "$@"; }
case $task in
quarter_three)
  E --pivot quarter -c policy:checkpoint=$pol --cases three-45 --batch 45 --out $out/three45.json
  E --pivot quarter -c policy:checkpoint=$pol -c @$B/pid_three_quarter.json --cases three-90:45-89 --batch 45 --out $out/three90_fresh.json
  E --pivot quarter -c policy:checkpoint=$pol --cases eight-15 --batch 15 --out $out/eight15.json
  E --pivot quarter -c policy:checkpoint=$pol -c @$B/pid_three_quarter.json --cases eight-30:15-29 --batch 15 --out $out/eight30_fresh.json
  ;;
mid_three)
  E --pivot mid -c policy:checkpoint=$pol --cases three-45 --batch 45 --out $out/three45.json
  E --pivot mid -c policy:checkpoint=$pol -c "$MID_KT" --cases three-90:45-89 --batch 45 --out $out/three90_fresh.json
  E --pivot mid -c policy:checkpoint=$pol --cases eight-15 --batch 15 --out $out/eight15.json
  E --pivot mid -c policy:checkpoint=$pol -c "$MID_TUNED" -c "$MID_KT" --cases eight-30:15-29 --batch 15 --out $out/eight30_fresh.json
  ;;
quarter_eight)
  E --pivot quarter -c policy:checkpoint=$pol --cases eight-15 --batch 15 --out $out/eight15.json
  E --pivot quarter -c policy:checkpoint=$pol -c @$B/pid_three_quarter.json --cases eight-30:15-29 --batch 15 --out $out/eight30_fresh.json
  ;;
quarter_single)
  E --pivot quarter -c policy:checkpoint=$pol --cases single-15 --batch 15 --out $out/single15.json
  E --pivot quarter -c policy:checkpoint=$pol -c @$B/pid_three_quarter.json --cases single-30:15-29 --batch 15 --out $out/single30_fresh.json
  ;;
esac
# Then: lab/runs/refined_eval.sh paired_TASK - OUTDIR (no simulation) writes the paired
# comparisons against the best classical controller of each set.
P() { .venv/bin/gustctrl paired "$@" | tail -1; }
case $task in
paired_quarter_three)
  P $out/three45.json --against $B/quarter_three45_pid_three.json --out $out/paired_three45.json
  P $out/three90_fresh.json --against $out/three90_fresh.json --baseline @$B/pid_three_quarter.json --out $out/paired_three90_fresh.json
  P $out/eight15.json --against $B/quarter_eight15.json --baseline @$B/pid_three_quarter.json --out $out/paired_eight15.json
  P $out/eight30_fresh.json --against $out/eight30_fresh.json --baseline @$B/pid_three_quarter.json --out $out/paired_eight30_fresh.json
  ;;
paired_mid_three)
  P $out/three45.json --against docs/results/ibpm_mid_three/pid_track.json --out $out/paired_three45.json
  P $out/three90_fresh.json --against $out/three90_fresh.json --baseline "$MID_KT" --out $out/paired_three90_fresh.json
  P $out/eight15.json --against docs/results/ibpm_mid_eight/baselines.json --baseline "$MID_TUNED" --out $out/paired_eight15.json
  P $out/eight30_fresh.json --against $out/eight30_fresh.json --baseline "$MID_TUNED" --out $out/paired_eight30_fresh.json
  P $out/eight30_fresh.json --against $out/eight30_fresh.json --baseline "$MID_KT" --out $out/paired_eight30_fresh_kt.json
  ;;
paired_quarter_eight)
  P $out/eight15.json --against $B/quarter_eight15.json --baseline @$B/pid_three_quarter.json --out $out/paired_eight15.json
  P $out/eight30_fresh.json --against $out/eight30_fresh.json --baseline @$B/pid_three_quarter.json --out $out/paired_eight30_fresh.json
  ;;
paired_quarter_single)
  P $out/single15.json --against $B/quarter_single15_pid_three.json --out $out/paired_single15.json
  P $out/single30_fresh.json --against $out/single30_fresh.json --baseline @$B/pid_three_quarter.json --out $out/paired_single30_fresh.json
  ;;
esac
