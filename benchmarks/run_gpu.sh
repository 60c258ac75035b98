#!/usr/bin/env bash
# The GPU benchmark runs recorded in RESULTS.md, in two parts that each fit a 10-minute call.
#   bash benchmarks/run_gpu.sh sensors OUT_DIR   # render + DSOM-Q
#   bash benchmarks/run_gpu.sh dqn OUT_DIR       # DQN throughput + time to 95 % in room8
#   bash benchmarks/run_gpu.sh all OUT_DIR       # both, trimmed to one call
#   bash benchmarks/run_gpu.sh packed OUT_DIR    # render with the previous paths (A/B) + launcher, both studies
#   bash benchmarks/run_gpu.sh batch OUT_DIR     # the report's batch-size table, camera CNN, one GPU
#   bash benchmarks/run_gpu.sh specs1 OUT_DIR    # the DSOM study + room8 camera DQN sweeps (specs)
#   bash benchmarks/run_gpu.sh round3 OUT_DIR    # issues 19/14: DQN breakdown 1024/4096/16384,
#        checkpoints at dqn_fast room8 1024 robots, DSOM-Q study (800 runs x 20k) through the
#        launcher, DQN throughput 4096/16384 with learning: ~480 s of timeouts, one 10-min call
#   bash benchmarks/run_gpu.sh camera OUT_DIR    # issue 26 part 3: room8 camera sweep, the
#        transfer to room10_partitions (init_from), the cross-room tests both ways; ~8 min
#   bash benchmarks/run_gpu.sh report OUT_DIR    # issue 25: the report's Table 1 / Table 2 specs
#        (one robot per run, 8 seeds), their cross-room tests; ~9 min
#   bash benchmarks/run_gpu.sh layouts OUT_DIR   # procedural rooms (fixed per robot), tested in
#        room8 / room10_partitions / house; ~6 min
#   bash benchmarks/run_gpu.sh rewards OUT_DIR   # issue 25: reward systems / epsilon strategies
#   bash benchmarks/run_gpu.sh epsilons OUT_DIR  #   (Table 1 setting, 8 seeds), one process per group;
#   bash benchmarks/run_gpu.sh comparisons OUT_DIR  # both at once (7 processes; not yet run as one call)
#   bash benchmarks/run_gpu.sh rewards+camera8 OUT_DIR  # reward systems beside the room8 camera
#        sweep at GPU scale (1,024 robots per run) and its tests in room8 / room10_partitions
#   bash benchmarks/run_gpu.sh ablation OUT_DIR  # issue 32: train/dqn_report_ablation.toml, one
#        process per case (9 x 8 seeds, Table 1 setting) beside train/dqn_room8_table1_long.toml
#        (greedy success against counted successes), each tested in room8; ~9 min
#   bash benchmarks/run_gpu.sh cases OUT_DIR SPEC...  # any specs' cases, one process each
#   [ROWS="reward epsilon adaptive batch"] bash benchmarks/run_gpu.sh rows OUT_DIR  # issue 32 item 3 with the final defaults: Table 2
#        from a room8 model (MODEL=file, else the Table 1 sweep first), the reward systems, epsilon
#        strategies, adaptive lr on/off and the batch-size table, 8 seeds each, one process per
#        group, each tested (room8; the batch table and Table 2 in room10_partitions too)
#   bash benchmarks/run_gpu.sh breakdown OUT_DIR  # issue 36: every part of a Table 1 move
#        (camera_lidar, Nature CNN, batch 32) at 1,024 / 4,096 / 16,384 robots; ~8 min
#   bash benchmarks/run_gpu.sh round3-cpu OUT_DIR  # the same steps at tiny sizes (CPU dry run,
#        ~5 min on 2 cores; uses .venv/bin/python when present, or $PY)
# Each benchmark prints JSON; stdout is kept in OUT_DIR/<name>.json, stderr in OUT_DIR/<name>.log.
set -u
part=${1:?part}; out=${2:?out dir}
mkdir -p "$out"
export PYTHONUNBUFFERED=1
PY=${PY:-python3}
if [ "$part" = round3-cpu ] && [ "$PY" = python3 ] && [ -x .venv/bin/python ]; then
  PY=.venv/bin/python
fi
run() {  # run NAME TIMEOUT_S ARGS...
  local name=$1 t=$2; shift 2
  echo "== $name: $*" >&2
  timeout "$t" "$PY" "$@" > "$out/$name.json" 2> "$out/$name.log"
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
  packed)
    run render 150 benchmarks/render.py --n-envs 1024 4096 16384 --ab --min-time 2
    run sweep_facing 120 benchmarks/sweep.py --preset facing_5a_eps0.1 --configs 8 --seeds 100 --rounds 1
    run sweep_dqn 170 benchmarks/sweep.py --preset dqn_fast --configs 2 --seeds 2 --rounds 1 \
      n_envs=256 n_chunks=8 obs=lidar network=mlp
    ;;
  batch)
    echo "== batch-size sweep" >&2
    timeout -s INT 480 python3 -m homing_jax.cli sweep train/sweeps/dqn_batch_size_gpu.toml \
      --out "$out/dqn_batch_size_gpu" > "$out/batch.log" 2>&1
    tail -n 12 "$out/batch.log"
    python3 train/scripts/plot_batch_size.py "$out/dqn_batch_size_gpu" --out "$out" \
      --device "1x $(nvidia-smi --query-gpu=name --format=csv,noheader | head -1)"
    ;;
  breakdown)  # one process per size: a size that runs out of time leaves the others' JSON
    export HOMING_JAX_NO_CACHE=1  # cold compiles
    for n in 1024 4096 16384; do
      run move_breakdown_$n 170 benchmarks/move_breakdown.py --n-envs $n --steps 10 --repeats 5
    done
    ;;
  round3|round3-cpu)  # 4 steps, 8 files back (json + log each); most wanted first
    export HOMING_JAX_NO_CACHE=1  # cold compiles: the figures of a first run
    if [ "$part" = round3 ]; then  # one H100: timeouts 200 + 40 + 130 + 120 = 490 s
      T=(200 40 130 120)
      BD=(--n-envs 1024 4096 16384 --steps-per-chunk 10 --chunks 3 --repeats 5 --calls 3)
      ST=(--seeds 100)
      CK=(--n-envs 1024 --n-chunks 8 --repeats 3 --replay-repeats 1 --rounds 2)
      TP=(--n-envs 4096 16384 --chunks 3)
    else  # CPU dry run: every step at tiny sizes (same code paths, report's CNN included)
      T=(400 120 400 400)
      BD=(--n-envs 4 --batch-sizes 16 --steps-per-chunk 4 --chunks 1 --repeats 1 --calls 1)
      ST=(--seeds 2 --n-iterations 200 --eval-every 100)
      CK=(--n-envs 4 --replay-size 800 --steps-per-chunk 4 --n-chunks 3 --batch-size 16
        --learning-starts 16 --repeats 1 --rounds 1)
      TP=(--obs lidar --network mlp --n-envs 4 --batch-sizes 16 --steps-per-chunk 4 --chunks 1)
    fi
    run dqn_breakdown "${T[0]}" benchmarks/dqn.py --breakdown "${BD[@]}"
    run dsom_q_study "${T[1]}" benchmarks/dsom_q.py --study "${ST[@]}"
    run checkpoint "${T[2]}" benchmarks/checkpoint.py "${CK[@]}"
    run dqn "${T[3]}" benchmarks/dqn.py "${TP[@]}"
    ;;
esac
case $part in
  specs1)  # the DSOM study and the report's room8 task (camera_lidar CNN, 4 seeds) as sweeps
    R=/tmp/runs; mkdir -p $R
    echo "== facing_study" >&2
    timeout 150 python3 -m homing_jax.cli sweep train/facing_study.toml --out $R/facing_study \
      > "$out/facing_study.log" 2>&1; echo "facing rc=$?" >&2; tail -n 3 "$out/facing_study.log"
    echo "== dqn_room8_camera" >&2
    timeout 380 python3 -m homing_jax.cli sweep train/dqn_room8_camera.toml \
      --out $R/dqn_room8_camera > "$out/dqn_room8.log" 2>&1; echo "dqn rc=$?" >&2
    tail -n 8 "$out/dqn_room8.log"
    python3 -c "from homing_jax.launch.runs import params_bytes as p; import sys; \
open(sys.argv[2], 'wb').write(p(sys.argv[1]))" $R/dqn_room8_camera "$out/room8_camera_best.msgpack"
    tar czf "$out/runs1.tgz" -C $R --exclude=ckpt --exclude=learner facing_study dqn_room8_camera
    ;;
  specs1short)  # the same, cut to fit a short device budget: room8 camera for 10 chunks
    R=/tmp/runs; mkdir -p $R
    timeout 100 python3 -m homing_jax.cli sweep train/facing_study.toml --out $R/facing_study \
      > "$out/facing_study.log" 2>&1; echo "facing rc=$?" >&2; tail -n 2 "$out/facing_study.log"
    timeout 260 python3 -m homing_jax.cli sweep train/dqn_room8_camera.toml n_chunks=10 \
      --out $R/dqn_room8_camera > "$out/dqn_room8.log" 2>&1; echo "dqn rc=$?" >&2
    tail -n 4 "$out/dqn_room8.log"
    tar czf "$out/runs1.tgz" -C $R --exclude=ckpt --exclude=learner facing_study dqn_room8_camera
    ;;
esac
sweep_part() {  # sweep_part NAME TIMEOUT_S SPEC [key=value ...]: run dir runs/NAME, log in OUT
  local name=$1 t=$2 spec=$3; shift 3
  echo "== sweep $name: $spec $*" >&2
  timeout -s INT "$t" "$PY" -m homing_jax.cli sweep "$spec" "$@" --out "runs/$name" \
    > "$out/$name.log" 2>&1
  echo "== $name rc=$?" >&2
  tail -n 14 "$out/$name.log" >&2
}
eval_part() {  # eval_part RUN NAME TIMEOUT_S key=value ...: greedy tests in another setting
  local run=$1 name=$2 t=$3; shift 3
  echo "== eval $run $*" >&2
  # --partial: a sweep cut by its time limit is tested as it stands (its summary says PARTIAL)
  timeout "$t" "$PY" -m homing_jax.cli eval "runs/$run" "$@" --partial --out "runs/$run/$name.json" \
    > "$out/$run.$name.log" 2>&1
  echo "== eval $run/$name rc=$?" >&2
  tail -n 8 "$out/$run.$name.log" >&2
}
pack() {  # pack ARCHIVE RUN...: the runs' results and best model, not their replay or learners
  local r
  for r in "${@:2}"; do
    "$PY" -c "from homing_jax.launch.runs import params_bytes as p; import sys
open(sys.argv[2], 'wb').write(p(sys.argv[1]))" "runs/$r" "runs/$r/best.msgpack" || true
  done
  tar czf "$out/$1.tgz" -C runs --exclude=ckpt --exclude=learner "${@:2}"
}
case $part in
  camera)  # the report's sensors at GPU scale: room8, then the transfer to room10_partitions
    sweep_part dqn_room8_camera 250 train/dqn_room8_camera.toml
    eval_part dqn_room8_camera eval_partitions 60 scene=room10_partitions max_steps=100
    sweep_part dqn_partitions_camera 230 train/dqn_partitions_camera.toml
    eval_part dqn_partitions_camera eval_room8 60 scene=room8 max_steps=60
    pack camera dqn_room8_camera dqn_partitions_camera
    ;;
  report)  # the report's one-robot Table 1 / Table 2 specs (8 seeds vmapped), the same specs
    # as the CPU runs (train/report_cpu.sh) but for their chunking, with the same tests
    sweep_part dqn_room8_table1 170 train/dqn_room8_table1.toml
    eval_part dqn_room8_table1 eval_room8 35
    eval_part dqn_room8_table1 eval_room10_partitions 35 scene=room10_partitions max_steps=100
    sweep_part dqn_partitions_table2 220 train/dqn_partitions_table2.toml
    eval_part dqn_partitions_table2 eval_room10_partitions 35
    eval_part dqn_partitions_table2 eval_room8 35 scene=room8 max_steps=60
    pack report dqn_room8_table1 dqn_partitions_table2
    ;;
  layouts)  # procedural rooms, then rooms never seen
    sweep_part dqn_layouts_camera 300 train/dqn_layouts_camera.toml
    eval_part dqn_layouts_camera eval_room8 60 scene=room8 max_steps=60
    eval_part dqn_layouts_camera eval_house 80 scene=house max_steps=100
    pack layouts dqn_layouts_camera
    ;;
esac
case $part in
  rewards|epsilons|comparisons|rewards+camera8)  # issue 25: the report's reward systems and/or epsilon
    # strategies (Table 1 setting): the committed CPU spec with its 4 seeds raised to 8 (vmapped)
    # and vmap_width removed, one process per static group (one-robot runs are latency-bound:
    # under MPS, when the machine has it, their kernels overlap), each group tested in room8
    # (100 greedy episodes per seed). The archive holds results, curves and logs, no model
    # (7 CNN models would pass the 16 MiB a file that comes back).
    export XLA_PYTHON_CLIENT_PREALLOCATE=false
    nvidia-cuda-mps-control -d 2>/dev/null && echo "== MPS on" >&2 || echo "== no MPS" >&2
    final=$out; out=runs/logs_$part; mkdir -p "$out" train/.gpu
    todo=()
    [ "$part" != epsilons ] && todo+=("train/dqn_reward_systems.toml reward simple dynamic in_sight max_distance")
    [ "${part%+*}" != rewards ] && todo+=("train/dqn_epsilon_strategies.toml strategy episodic episodic_action reward")
    names=()
    for line in "${todo[@]}"; do
      set -- $line; spec=$1 key=$2; shift 2
      for v in "$@"; do
        name="$(basename "$spec" .toml)@$v"
        sed -e '/^vmap_width/d' -e 's/^seeds = 4/seeds = 8/' \
          -e "s/^$key = \[.*\]/$key = [\"$v\"]/" "$spec" > "train/.gpu/$name.toml"
        ( sweep_part "$name" "${SWEEP_S:-450}" "train/.gpu/$name.toml" 2>/dev/null
          eval_part "$name" eval_room8 "${EVAL_S:-90}" 2>/dev/null
          echo "== $name: $(tail -n 1 "$out/$name.log")" >&2 ) &
        names+=("$name")
      done
    done
    cam=()
    if [ "$part" = rewards+camera8 ]; then  # meanwhile, the report's sensors at GPU scale
      # (1,024 robots per run, 4 seeds) in room8, tested there and in room10_partitions
      cam=(dqn_room8_camera)
      sweep_part dqn_room8_camera "${CAMERA_S:-300}" train/dqn_room8_camera.toml
      eval_part dqn_room8_camera eval_room8 50 2>/dev/null
      eval_part dqn_room8_camera eval_room10_partitions 60 scene=room10_partitions max_steps=100
    fi
    wait
    for n in "${names[@]}"; do echo "== $n"; tail -n 3 "$out/$n.eval_room8.log"; done
    tar czf "$final/${part/+/_}.tgz" -C runs --exclude=ckpt --exclude=learner \
      --exclude=best.msgpack "${names[@]}" "${cam[@]}" "logs_$part"
    echo quit | nvidia-cuda-mps-control 2>/dev/null || true
    ;;
esac
case $part in
  ablation|cases)  # one process per [[axes.cases]] entry of each spec (split_cases.py), all at
    # once under MPS where the machine has it, each tested in its own room (100 greedy episodes
    # per seed); the report case of the ablation also in room10_partitions. The archive holds
    # results, curves, logs and the report case's best model (init_from of a later call).
    export XLA_PYTHON_CLIENT_PREALLOCATE=false
    nvidia-cuda-mps-control -d 2>/dev/null && echo "== MPS on" >&2 || echo "== no MPS" >&2
    final=$out; out=runs/logs_$part; mkdir -p "$out" train/.gpu
    if [ "$part" = ablation ]; then specs=(train/dqn_report_ablation.toml); else specs=("${@:3}"); fi
    names=()
    for spec in "${specs[@]}"; do
      for f in $("$PY" train/scripts/split_cases.py "$spec" train/.gpu); do
        names+=("$(basename "$f" .toml)")
      done
    done
    for name in "${names[@]}"; do
      ( sweep_part "$name" "${SWEEP_S:-420}" "train/.gpu/$name.toml" 2>/dev/null
        eval_part "$name" eval_room8 "${EVAL_S:-70}" 2>/dev/null
        echo "== $name: $(tail -n 1 "$out/$name.log")" >&2 ) &
    done
    long=()
    if [ "$part" = ablation ]; then  # greedy success against counted successes (no budget stop)
      long=(dqn_room8_table1_long)
      ( sweep_part dqn_room8_table1_long "${SWEEP_S:-420}" train/dqn_room8_table1_long.toml \
          2>/dev/null ) &
    fi
    wait
    rep="dqn_report_ablation@report"
    if [ "$part" = ablation ] && [ -d "runs/$rep" ]; then
      eval_part "$rep" eval_room10_partitions 60 scene=room10_partitions max_steps=100
      "$PY" -c "from homing_jax.launch.runs import params_bytes as p; import sys
open(sys.argv[2], 'wb').write(p(sys.argv[1]))" "runs/$rep" "runs/$rep/best.msgpack" || true
    fi
    for n in "${names[@]}"; do echo "== $n"; tail -n 3 "$out/$n.eval_room8.log"; done
    tar czf "$final/$part.tgz" -C runs --exclude=ckpt --exclude=learner "${names[@]}" \
      "${long[@]}" "logs_$part"
    echo quit | nvidia-cuda-mps-control 2>/dev/null || true
    ;;
esac
case $part in
  rows)
    export XLA_PYTHON_CLIENT_PREALLOCATE=false
    nvidia-cuda-mps-control -d 2>/dev/null && echo "== MPS on" >&2 || echo "== no MPS" >&2
    final=$out; out=runs/logs_$part; mkdir -p "$out" train/.gpu
    names=()
    split() {  # split SPEC AXIS: one spec per value, 8 seeds, side by side on the GPU
      for f in $("$PY" train/scripts/split_cases.py "$1" train/.gpu --axis "$2" seeds=8 \
          vmap_width=); do names+=("$(basename "$f" .toml)"); done
    }
    # ROWS picks the groups (default all four). One H200 with 17 one-robot processes ran each
    # at about 4 moves/s (10 processes: about 25), too slow for a 10-minute call: at most about
    # 8 processes a call, e.g. ROWS=reward (4 + Table 2) or ROWS="epsilon adaptive" (5 + 1).
    # ROWS=none runs no group (Table 2 and CASES only).
    rows=" ${ROWS:-reward epsilon adaptive batch} "
    [[ $rows == *" reward "* ]] && split train/dqn_reward_systems.toml reward
    [[ $rows == *" epsilon "* ]] && split train/dqn_epsilon_strategies.toml strategy
    [[ $rows == *" adaptive "* ]] && split train/dqn_adaptive_lr.toml adaptive_lr
    [[ $rows == *" batch "* ]] && split train/dqn_batch_size.toml batch_size
    for spec in ${CASES:-}; do  # CASES: specs whose [[axes.cases]] run beside (tested in room8)
      for f in $("$PY" train/scripts/split_cases.py "$spec" train/.gpu); do
        names+=("$(basename "$f" .toml)")
      done
    done
    for name in "${names[@]}"; do
      ( sweep_part "$name" "${SWEEP_S:-420}" "train/.gpu/$name.toml" 2>/dev/null
        case $name in
          dqn_batch_size@*) eval_part "$name" eval_room10_partitions "${EVAL_S:-70}" 2>/dev/null ;;
          *) eval_part "$name" eval_room8 "${EVAL_S:-70}" 2>/dev/null ;;
        esac
        echo "== $name: $(tail -n 1 "$out/$name.log")" >&2 ) &
    done
    (  # Table 2 (room10_partitions) retrained from the room8 model, tested in both rooms
      t2=(train/dqn_partitions_table2.toml)
      if [ -n "${MODEL:-}" ]; then
        sed "s|^init_from = .*|init_from = \"$(realpath "$MODEL")\"|" train/dqn_partitions_table2.toml \
          > train/.gpu/dqn_partitions_table2.toml
        t2=(train/.gpu/dqn_partitions_table2.toml)
      else
        sweep_part dqn_room8_table1 200 train/dqn_room8_table1.toml 2>/dev/null
        sed "s|^init_from = .*|init_from = \"$(realpath runs/dqn_room8_table1)\"|" \
          train/dqn_partitions_table2.toml > train/.gpu/dqn_partitions_table2.toml
        t2=(train/.gpu/dqn_partitions_table2.toml)
      fi
      sweep_part dqn_partitions_table2 "${T2_S:-430}" "${t2[@]}" 2>/dev/null
      eval_part dqn_partitions_table2 eval_room10_partitions "${EVAL_S:-70}" 2>/dev/null
      eval_part dqn_partitions_table2 eval_room8 "${EVAL_S:-70}" scene=room8 max_steps=60 2>/dev/null ) &
    wait
    tar czf "$final/$part.tgz" -C runs --exclude=ckpt --exclude=learner "${names[@]}" \
      dqn_partitions_table2 "logs_$part" $( [ -d runs/dqn_room8_table1 ] && echo dqn_room8_table1 )
    echo quit | nvidia-cuda-mps-control 2>/dev/null || true
    ;;
esac
