#!/usr/bin/env bash
# The GPU check of the batched-plant work, prepared to run as one command on a machine with
# a CUDA GPU and no network (docs/plant.md, "GPU"). It records, with the device named:
#   1. plate-steps per second of the batched float32 plant at B = 24, 72 and 256 on the GPU,
#      beside the float64 single plate on the CPU timed in the same run (bar: >= 10,000
#      plate-steps/s at B = 72 on one H100);
#   2. float32 on the GPU against the float64 reference on the CPU, under P control, on
#      two single-gust cases at each pivot (lift rel. L2 and reward difference);
#   3. one PPO iteration of configs/ibpm_mid_single_pretrain_kp50.json (24 envs x 100
#      steps, 8 epochs) with the batched plant on the GPU.
#
# Here (a machine with PyPI), once, to fetch the two dependencies that such an image may
# lack (gymnasium and python-control) as wheels into the ignored folder .whl:
#     bash benchmarks/gpu_check.sh --prepare
# There, from the repository root, carrying .whl (about 2 MB), with a time limit of 8 min:
#     bash benchmarks/gpu_check.sh "$OUT"
# Everything lands in the folder given (default gpu-check/): device.txt, bench_plant.json,
# float32_accuracy_cuda.json, bench_ppo_cuda.json and check.log. Exit status: non-zero if
# there is no CUDA device or any step fails. GPU_CHECK_DEVICE=cpu runs the same steps on
# the CPU (a rehearsal of the script, about 6 min on one core; PYTHON=.venv/bin/python here).
set -o pipefail

if [ "$1" = "--prepare" ]; then
    grep -qx '/.whl/' .git/info/exclude 2>/dev/null || echo '/.whl/' >> .git/info/exclude
    python3 -m pip download -q --no-deps --only-binary=:all: --python-version 3.12 \
        --implementation cp --platform manylinux2014_x86_64 --platform any -d .whl \
        "gymnasium==1.4.0" "farama-notifications==0.0.6" "control==0.10.2" || exit 1
    ls -l .whl
    exit 0
fi

out=${1:-gpu-check}
dev=${GPU_CHECK_DEVICE:-cuda}
py=${PYTHON:-python3}  # the interpreter that has torch (python3 on the device image)
mkdir -p "$out" || exit 1
export PYTHONUNBUFFERED=1 PYTHONPATH="$PWD" GUSTCTRL_CACHE=/tmp/gustctrl-cache
if [ -d .whl ]; then
    $py -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade \
        --target /tmp/site .whl/*.whl || exit 1
    export PYTHONPATH="/tmp/site:$PWD"
fi
log="$out/check.log"
step() {  # step NAME COMMAND...: run one step, its output to the log, stop on failure
    local name=$1; shift
    echo "== $name: $*" | tee -a "$log"
    local t0=$SECONDS
    "$@" 2>&1 | tee -a "$log" || { echo "== $name failed" | tee -a "$log"; exit 1; }
    echo "== $name: $((SECONDS - t0)) s" | tee -a "$log"
}

step device $py -c "
import platform, sys, torch
if '$dev' == 'cpu':
    name = 'cpu: ' + (platform.processor() or platform.machine())
elif not torch.cuda.is_available():
    sys.exit('no CUDA device: this check is for a machine with a GPU')
else:
    name = torch.cuda.get_device_name(0)
print('torch', torch.__version__, 'CUDA', torch.version.cuda)
print('device', name)
open('$out/device.txt', 'w').write(name + chr(10))
"
step bench_plant sh -c "$py -m gustctrl.cli bench plant --device $dev --batch 24,72,256 \
    --dtype float32 --repeats 3 --steps 10 --json > '$out/bench_plant.json' && cat '$out/bench_plant.json'"
step float32_accuracy $py benchmarks/float32_accuracy.py --cases single-15:0,3 \
    --runs mid:50,mid:60,quarter:2 --device "$dev" --json "$out/float32_accuracy_cuda.json"
step bench_ppo sh -c "$py benchmarks/bench_ppo.py --plant ibpm --vectors batched \
    --device $dev --repeats 1 --json > '$out/bench_ppo_cuda.json' && cat '$out/bench_ppo_cuda.json'"
echo "== done" | tee -a "$log"
