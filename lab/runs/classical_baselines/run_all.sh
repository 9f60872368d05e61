#!/bin/bash
# The IBPM evaluations of the classical baselines (docs/evaluation.md, "The best classical
# controller per task"), in priority order, one worker, niced. Run from the repository root.
set -e
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1
D=lab/runs/classical_baselines
G=".venv/bin/gustctrl"
ev() { echo "== $(date -u +%T) evaluate $*"; nice -n 10 $G evaluate --plant ibpm --workers 1 --no-progress "$@"; }
tune() {  # pivot x0 kp
  echo "== $(date -u +%T) tune PID on train:three-6 at $1"
  nice -n 10 $G sweep pid --plant ibpm --pivot $1 --cases train:three-6 --eval-cases '' \
    --budget 10 --x0 $2 --compare-kp $3 --stable-on fitted --workers 1 --batch 6 \
    --no-progress --out $D/pid_three_$1_tune
  python3 -c "import json; json.dump(json.load(open('$D/pid_three_$1_tune/tune.json'))['tuned']['spec'], open('$D/pid_three_$1.json', 'w'), indent=1)"
}
[ -f $D/quarter_three45_lqg_hinf.json ] || ev --pivot quarter -c @$D/lqg_quarter.json -c @$D/hinf_quarter.json --cases three-45 --batch 45 --out $D/quarter_three45_lqg_hinf.json
[ -f $D/pid_three_quarter.json ] || tune quarter 5.425375041170585,285.46830835943086,0.04611685804459731 2
[ -f $D/quarter_three45_pid_three.json ] || ev --pivot quarter -c @$D/pid_three_quarter.json --cases three-45 --batch 45 --out $D/quarter_three45_pid_three.json
[ -f $D/quarter_single15_pid_three.json ] || ev --pivot quarter -c @$D/pid_three_quarter.json --cases single-15 --batch 15 --out $D/quarter_single15_pid_three.json
[ -f $D/mid_three45_lqg_hinf.json ] || ev --pivot mid -c @$D/lqg_mid.json -c @$D/hinf_mid.json --cases three-45 --batch 45 --out $D/mid_three45_lqg_hinf.json
[ -f $D/pid_three_mid.json ] || tune mid 32.35064822786476,1924.8554025343649,1.9997567895534982 50
[ -f $D/mid_three45_pid_three.json ] || ev --pivot mid -c @$D/pid_three_mid.json --cases three-45 --batch 45 --out $D/mid_three45_pid_three.json
[ -f $D/quarter_eight15.json ] || ev --pivot quarter -c @$D/lqg_quarter.json -c @$D/hinf_quarter.json -c @$D/pid_three_quarter.json --cases eight-15 --batch 15 --out $D/quarter_eight15.json
[ -f $D/mid_eight15.json ] || ev --pivot mid -c @$D/lqg_mid.json -c @$D/hinf_mid.json -c @$D/pid_three_mid.json --cases eight-15 --batch 15 --out $D/mid_eight15.json
echo "== $(date -u +%T) done"
