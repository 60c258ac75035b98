#!/usr/bin/env bash
# Issue 32 item 3 on one GPU over several warm 10-minute calls: a detached scheduler runs
#   * the chain: the report case of train/dqn_report_ablation.toml (Table 1 setting, 8 seeds) ->
#     Table 2 (train/dqn_partitions_table2.toml, init_from that run) -> its tests in
#     room10_partitions and room8; the report case is tested in room8 and room10_partitions;
#   * the groups, 8 seeds each, one process per static value, each tested (room8; the batch
#     table in room10_partitions): epsilon strategies episodic / reward, adaptive lr off, batch
#     sizes 2..128. The report case is the episodic + per-action / adaptive-lr-on configuration
#     of those specs (their other value), so it is not run twice.
# At most MAXJ processes at once (default 7, the chain counted as one), chain first.
#   bash benchmarks/rows_chain.sh start          # launch the scheduler (setsid), return at once
#   bash benchmarks/rows_chain.sh wait UNTIL OUT # print progress until epoch UNTIL (or all done),
#                                                # pack every finished result into OUT/NAME.tgz
#   MODEL=FILE ... start: Table 2 from that room8 model (no report-case run); SKIP="NAME ...":
#   groups not to run.
#   echo EPOCH > runs/logs_chain/t2_end          # Table 2 is stopped (SIGTERM) at EPOCH, then tested
# Runs in runs/, logs in runs/logs_chain. Archives hold results, curves, logs and the report
# case's best model (report_model.msgpack), no checkpoints.
set -u
PY=${PY:-python3}
L=runs/logs_chain
mkdir -p "$L" train/.gpu
export PYTHONUNBUFFERED=1 XLA_PYTHON_CLIENT_PREALLOCATE=false
REP="dqn_report_ablation@report"
T2=dqn_partitions_table2

sweep() {  # sweep NAME TIMEOUT_S SPEC: SIGINT at the timeout (a partial run stays testable)
  echo "$(date +%s) start $1" >> "$L/events"
  timeout -s INT "$2" "$PY" -m homing_jax.cli sweep "$3" --out "runs/$1" > "$L/$1.log" 2>&1
  echo "$(date +%s) swept $1 rc=$?" >> "$L/events"
}
evaluate() {  # evaluate NAME ROOM key=value...
  local n=$1 room=$2; shift 2
  timeout "${EVAL_S:-150}" "$PY" -m homing_jax.cli eval "runs/$n" "$@" --partial \
    --out "runs/$n/eval_$room.json" > "$L/$n.eval_$room.log" 2>&1
  echo "$(date +%s) eval $n $room rc=$?" >> "$L/events"
}
chain() {
  local src=${MODEL:-}  # MODEL: a room8 model file (or run) to start Table 2 from, no report run
  if [ -z "$src" ]; then
    sweep "$REP" "${T1_S:-500}" "train/.gpu/$REP.toml"
    "$PY" -c "from homing_jax.launch.runs import params_bytes as p; import sys
open(sys.argv[2], 'wb').write(p(sys.argv[1]))" "runs/$REP" "$L/report_model.msgpack" || true
    ( evaluate "$REP" room8; evaluate "$REP" room10_partitions scene=room10_partitions \
        max_steps=100 ) &
    src=runs/$REP
  fi
  sed "s|^init_from = .*|init_from = \"$(realpath "$src")\"|" train/$T2.toml > train/.gpu/$T2.toml
  echo "$(date +%s) start $T2" >> "$L/events"
  "$PY" -m homing_jax.cli sweep train/.gpu/$T2.toml --out runs/$T2 > "$L/$T2.log" 2>&1 &
  local pid=$! killer=
  # stop at the epoch in t2_end: SIGTERM (the sweep's graceful stop at the next chunk end), a
  # second one 150 s later. Not SIGINT: a background job of a non-interactive shell starts with
  # SIGINT ignored, and Python then keeps it ignored (the first GPU call of this script sent
  # SIGINT and the sweep ran on).
  while kill -0 $pid 2>/dev/null; do
    if [ -f "$L/t2_end" ] && [ "$(date +%s)" -ge "$(cat "$L/t2_end")" ]; then
      kill -TERM $pid; echo "$(date +%s) SIGTERM $T2" >> "$L/events"; rm -f "$L/t2_end"
      ( sleep 150; kill -TERM $pid 2>/dev/null ) & killer=$!
    fi
    sleep 5
  done
  wait $pid; echo "$(date +%s) swept $T2 rc=$?" >> "$L/events"
  [ -n "$killer" ] && kill $killer 2>/dev/null
  evaluate $T2 room10_partitions & evaluate $T2 room8 scene=room8 max_steps=60 & wait
  echo "$(date +%s) chain done" >> "$L/events"
}
group() {  # group NAME ROOM
  sweep "$1" "${GROUP_S:-900}" "train/.gpu/$1.toml"
  if [ "$2" = room8 ]; then evaluate "$1" room8; else
    evaluate "$1" room10_partitions; fi
}
sched() {
  nvidia-cuda-mps-control -d 2>/dev/null && echo "MPS on" >> "$L/events" || echo "no MPS" >> "$L/events"
  "$PY" train/scripts/split_cases.py train/dqn_report_ablation.toml train/.gpu > /dev/null
  names=()
  for a in "dqn_epsilon_strategies strategy" "dqn_adaptive_lr adaptive_lr" \
      "dqn_batch_size batch_size"; do
    set -- $a
    for f in $("$PY" train/scripts/split_cases.py train/$1.toml train/.gpu --axis $2 seeds=8 \
        vmap_width=); do names+=("$(basename "$f" .toml)"); done
  done
  chain &
  for n in "${names[@]}"; do
    case $n in *@episodic_action|*@true) continue ;; esac  # = the report case
    case " ${SKIP:-} " in *" $n "*) continue ;; esac  # SKIP: names done in an earlier call
    while [ "$(jobs -rp | wc -l)" -ge "${MAXJ:-7}" ]; do sleep 5; done
    case $n in dqn_batch_size@*) group "$n" room10_partitions & ;; *) group "$n" room8 & ;; esac
    sleep 2
  done
  wait
  echo "$(date +%s) all done" >> "$L/events"
}
case ${1:?start|wait|sched} in
  start) setsid nohup bash "$0" sched > "$L/sched.log" 2>&1 < /dev/null & echo "started $!" ;;
  sched) sched ;;
  wait)
    until=${2:?epoch}; out=${3:?out}
    while [ "$(date +%s)" -lt "$until" ] && ! grep -q "all done" "$L/events" 2>/dev/null; do
      sleep 10
    done
    cat "$L/events"
    for f in "$L"/*.log; do echo "-- $f"; tail -c 300 "$f" | tr '\r' '\n' | tail -n 2; done
    done_runs=$(ls -d runs/*/ | xargs -n1 basename | grep -v logs_chain)
    tar czf "$out/rows_chain.tgz" -C runs --exclude=ckpt --exclude=learner \
      --exclude=best.msgpack $done_runs logs_chain
    ls -la "$out"
    ;;
esac
