#!/bin/sh
# The report's (001) one-robot experiments as a chain of committed specs, each resumable
# (in the background: nohup sh train/report_cpu.sh > runs/report_cpu.log 2>&1 &):
# rerun the script after a kill and every step continues where it stopped (a finished sweep
# or an eval file already written is skipped). Runs on whatever JAX finds (CPU or GPU):
#   sh train/report_cpu.sh            # HJ="python -m homing_jax.cli" to use a checkout
# then: python train/scripts/report_runs.py --out docs/figures (summary CSV/JSON + figures).
set -e
HJ=${HJ:-homing-jax}
R=${RUNS:-runs}
sweep() {  # sweep SPEC RUN: start, or resume a stopped one; progress lines go to RUN.log
  if [ -f "$2/summary.json" ]; then return 0; fi
  if [ -f "$2/spec.toml" ]; then set -- "$1" "$2" --resume; fi
  spec=$1; run=$2; shift 2
  $HJ sweep "$spec" --out "$run" "$@" >> "$run.log" 2>&1
}
ev() {  # ev RUN NAME key=value...: 100 greedy test episodes per seed
  run=$1; name=$2; shift 2
  if [ ! -f "$run/eval_$name.json" ]; then $HJ eval "$run" "$@" --out "$run/eval_$name.json"; fi
}
# Table 1 (room8), then the room8 model tested in room10_partitions (report: 52/100)
sweep train/dqn_room8_table1_cpu.toml "$R/dqn_room8_table1_cpu"
ev "$R/dqn_room8_table1_cpu" room8
ev "$R/dqn_room8_table1_cpu" room10_partitions scene=room10_partitions max_steps=100
# Table 2: room10_partitions retrained from the room8 model (report: 63/100), then tested in
# room8 (report: always found)
sweep train/dqn_partitions_table2_cpu.toml "$R/dqn_partitions_table2_cpu"
ev "$R/dqn_partitions_table2_cpu" room10_partitions
ev "$R/dqn_partitions_table2_cpu" room8 scene=room8 max_steps=60
