"""Cost of the LAPACK-safe evaluation calls: ``evaluate_sweep`` in safe-size calls vs one call.

    XLA_FLAGS=--xla_force_host_platform_device_count=4 python benchmarks/eval_chunks.py RUN_DIR

Each mode runs twice in this process (the first compiles; the second is timed: wall and
process CPU seconds). One call of all runs can hang XLA:CPU's pool on a small host (see
``homing_jax/launch/lapack_batch.py``); the four fake devices of the command above avoided it
in every try here, which is what makes the comparison possible. Prints one JSON object.
"""

from __future__ import annotations

import json
import sys
import time

import jax

from homing_jax.io.console import import_mjx_quietly
from homing_jax.launch.runs import evaluate_sweep


def _timed(run_dir: str, runs_per_call: int | None) -> dict:
    evaluate_sweep(run_dir, runs_per_call=runs_per_call)  # compile
    t0, c0 = time.perf_counter(), time.process_time()
    rows = evaluate_sweep(run_dir, runs_per_call=runs_per_call)
    return {"wall_s": round(time.perf_counter() - t0, 2),
            "cpu_s": round(time.process_time() - c0, 2),
            "success_rate": [r["success_rate"] for r in rows]}  # fmt: skip


def main() -> None:
    import_mjx_quietly()
    run_dir = sys.argv[1]
    out = {"device": str(jax.devices()[0]), "n_devices": jax.device_count(),
           "safe": _timed(run_dir, None), "one_call": _timed(run_dir, 10**9)}  # fmt: skip
    out["wall_ratio"] = round(out["safe"]["wall_s"] / out["one_call"]["wall_s"], 3)
    print(json.dumps(out))


if __name__ == "__main__":
    main()
