#!/usr/bin/env bash
# The GPU benchmark runs recorded in RESULTS.md, in two parts that each fit a 10-minute call.
#   bash benchmarks/run_gpu.sh sensors OUT_DIR   # render + DSOM-Q
#   bash benchmarks/run_gpu.sh dqn OUT_DIR       # DQN throughput + time to 95 % in room8
#   bash benchmarks/run_gpu.sh all OUT_DIR       # both, trimmed to one call
#   bash benchmarks/run_gpu.sh study OUT_DIR     # the procedural-room DQN study (train/run_dqn_gpu.py)
# Each benchmark prints JSON; stdout is kept in OUT_DIR/<name>.json, stderr in OUT_DIR/<name>.log.
set -u
part=${1:?part}; out=${2:?out dir}
mkdir -p "$out"
export PYTHONUNBUFFERED=1
run() {  # run NAME TIMEOUT_S ARGS...
  local name=$1 t=$2; shift 2
  echo "== $name: $*" >&2
  timeout "$t" python3 "$@" > "$out/$name.json" 2> "$out/$name.log"
  echo "== $name rc=$?" >&2
  tail -c 3000 "$out/$name.json"
}
case $part in
  sensors)
    run render 240 benchmarks/render.py --n-envs 1024 4096 16384
    run dsom_q 60 benchmarks/dsom_q.py --agents 1 100 1000 10000 100000
    run dsom_q_study 120 benchmarks/dsom_q.py --study --seeds 100
    ;;
  all)  # everything in one 10-minute call, trimmed
    run render 150 benchmarks/render.py --n-envs 1024 4096 16384
    run dqn 120 benchmarks/dqn.py --n-envs 1024 4096 --batch-sizes 32 256
    run dsom_q 40 benchmarks/dsom_q.py --agents 1 100 1000 10000 100000
    run dsom_q_study 70 benchmarks/dsom_q.py --study --seeds 100
    run dqn_skill 150 benchmarks/dqn.py --time-to-skill --n-envs 1024 --target 0.95 --budget-s 120
    ;;
  core)  # the target figures only (no time-to-skill)
    run render 150 benchmarks/render.py --n-envs 1024 4096 16384
    run dqn 120 benchmarks/dqn.py --n-envs 1024 4096 --batch-sizes 32 256
    run dsom_q_study 70 benchmarks/dsom_q.py --study --seeds 100
    run dsom_q 40 benchmarks/dsom_q.py --agents 1 100 1000 10000 100000
    ;;
  dqn)
    run dqn 200 benchmarks/dqn.py --n-envs 256 1024 4096 --batch-sizes 32 256
    run dqn_skill_cnn 230 benchmarks/dqn.py --time-to-skill --n-envs 1024 --batch-sizes 256 \
      --updates-per-step 4 --target 0.95 --budget-s 190
    run dqn_skill_mlp 150 benchmarks/dqn.py --time-to-skill --obs lidar --network mlp \
      --n-envs 1024 --batch-sizes 256 --updates-per-step 4 --budget-s 100
    ;;
  study)
    echo "== study" >&2
    timeout 560 python3 train/run_dqn_gpu.py --stages layouts --obs lidar --n-envs 1024 \
      --updates-per-step 4 --target 1.01 --budget-s 380 --total-s 550 --out "$out/layouts" \
      > "$out/study.log" 2>&1
    tail -n 8 "$out/study.log"
    ;;
esac
