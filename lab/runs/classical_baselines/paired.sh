#!/bin/bash
# gustctrl paired: the best shipped transformers of each task against the best classical
# controller of that task (controllers/baselines.json, best_for), and the PID tuned on three
# gusts against the single-gust PID. No simulation: it reads the evaluation JSONs.
# Run from the repository root after run_all.sh.
set -e
D=lab/runs/classical_baselines
MID_PID="pid:kp=32.35064822786476,ki=1924.8554025343649,kd=1.9997567895534982,tf=0.03"
P() { echo "== $1"; shift; .venv/bin/gustctrl paired "$@"; }
P "quarter single-15: ibpm_quarter_single (iteration 185 is the shipped one)" \
  controllers/ibpm_quarter_single/eval_last5_single15.json \
  --against $D/quarter_single15_pid_three.json --out $D/paired_quarter_single15.json
P "quarter three-45: ibpm_quarter_three (iteration 43 is the shipped one)" \
  controllers/ibpm_quarter_three/eval_last5_three45.json \
  --against $D/quarter_three45_pid_three.json --out $D/paired_quarter_three45.json
P "quarter eight-15: ibpm_quarter_three" controllers/ibpm_quarter_three/eval_eight15.json \
  --against $D/quarter_eight15.json --baseline @$D/pid_three_quarter.json \
  --out $D/paired_quarter_eight15.json
P "mid three-45: ibpm_mid_three_pid, ibpm_mid_three_residual" \
  controllers/ibpm_mid_three_pid/eval_three45.json controllers/ibpm_mid_three_residual/eval_three45.json \
  --against docs/results/ibpm_mid_three/pid_track.json --out $D/paired_mid_three45.json
P "mid eight-15: ibpm_mid_three_pid, ibpm_mid_three_residual" \
  controllers/ibpm_mid_three_pid/eval_eight15.json controllers/ibpm_mid_three_residual/eval_eight15.json \
  --against docs/results/ibpm_mid_eight/baselines.json \
  --baseline "$MID_PID,kt=31.024905346134517,cl_ref=0,dt_control=0.03,bumpless=true" \
  --out $D/paired_mid_eight15.json
P "quarter: the PID tuned on three gusts against the single-gust PID, single-15" \
  $D/quarter_single15_pid_three.json --against $D/quarter_single15_pid_single.json
P "quarter three-45" $D/quarter_three45_pid_three.json \
  --against docs/results/ibpm_pid_quarter_stable/three45.json
P "quarter eight-15" $D/quarter_eight15.json --against docs/results/ibpm_pid_quarter_stable/eight15.json
P "mid three-45" $D/mid_three45_pid_three.json --against docs/results/ibpm_mid_three/pid.json
P "mid eight-15" $D/mid_eight15.json --against docs/results/ibpm_mid_eight/baselines.json \
  --baseline "$MID_PID,kt=31.024905346134517,cl_ref=0,dt_control=0.03,bumpless=true"
