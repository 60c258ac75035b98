"""Where a sweep chunk's time goes between host and device: dispatch patterns side by side.

    python benchmarks/dispatch.py --preset facing_5a_eps0.1 --configs 8 --seeds 100

The launcher's overhead (``benchmarks/sweep.py``) is a fixed cost per chunk; this benchmark
takes one sweep group's compiled chunk program and times ways of driving it, each over the
same steady chunks on the same device, so that the cost of each ingredient of the launcher's
loop (blocking on the carry, copying metrics to the host, a worker thread, donation) shows up
as its own ratio against the bare blocking loop:

* ``block``: dispatch, then ``block_until_ready(carry, metrics)`` (the ``direct`` side of
  ``benchmarks/sweep.py``);
* ``block_get``: as ``block``, then ``device_get(metrics)`` on the main thread;
* ``async``: dispatch only; one block at the end (the device's own pace);
* ``async_get_prev``: dispatch chunk k, then ``device_get`` chunk k-1's metrics;
* ``async_copy_get_prev``: as ``async_get_prev`` with ``copy_to_host_async`` at dispatch;
* ``async_get_every_N``: dispatch only, ``device_get`` of the last N chunks' metrics every N;
* ``async_nodonate``: ``async`` with a program that does not donate the carry;
* ``launcher``: :func:`homing_jax.launch.sweep.run_sweep`, quiet, no checkpoints.

Per pattern: mean seconds per chunk (steady: the first chunk of each is left out), the mean
time inside the dispatch call, and the ratio to ``block``. Prints one JSON object with the
device named.
"""

from __future__ import annotations

import homing_jax

homing_jax.import_mjx_quietly()

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import sweep as sweep_bench  # noqa: E402  (the sweep benchmark's spec builder and stand-in)

from homing_jax.cli import parse_assignments  # noqa: E402
from homing_jax.launch import presets, sweep  # noqa: E402


def _setup(spec: dict):
    groups, _ = sweep.plan(sweep.parse_spec(spec))
    g = groups[0]
    mesh = jax.sharding.Mesh(np.array(jax.devices()), ("runs",))
    sharding = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("runs"))
    batches, size = sweep._batches(g, spec["seeds"], None, len(jax.devices()))
    keys, hyper = sweep._batch_inputs(g, batches[0], size, 0, sharding)
    init = jax.jit(jax.vmap(g.trainer.init), out_shardings=sharding)
    donate = jax.jit(jax.vmap(g.trainer.run_chunk), donate_argnums=0, out_shardings=sharding)
    keep = jax.jit(jax.vmap(g.trainer.run_chunk), out_shardings=sharding)
    return init, donate, keep, keys, hyper


def _drive(pattern: str, init, chunk, keys, hyper, n: int, every: int = 1):
    carry = init(keys, hyper)
    carry, m = chunk(carry, hyper)  # compile (first time) and warm up
    jax.block_until_ready((carry, m))
    dispatch, pending = [], []
    t_start = time.perf_counter()
    for _ in range(n):
        t0 = time.perf_counter()
        carry, m = chunk(carry, hyper)
        dispatch.append(time.perf_counter() - t0)
        if pattern == "block":
            jax.block_until_ready((carry, m))
        elif pattern == "block_get":
            jax.block_until_ready((carry, m))
            jax.device_get(m)
        elif pattern in ("async_get_prev", "async_copy_get_prev"):
            if pattern == "async_copy_get_prev":
                for leaf in jax.tree.leaves(m):
                    leaf.copy_to_host_async()
            if pending:
                jax.device_get(pending.pop())
            pending.append(m)
        elif pattern == "async_get_every":
            pending.append(m)
            if len(pending) >= every:
                jax.device_get(pending)
                pending = []
    jax.device_get(pending)
    jax.block_until_ready((carry, m))
    total = time.perf_counter() - t_start
    return {"chunk_s": total / n, "dispatch_s": float(np.mean(dispatch)),
            "dispatch_max_s": float(np.max(dispatch))}  # fmt: skip


def _launcher(spec: dict) -> dict:
    with tempfile.TemporaryDirectory() as out:
        res = sweep.run_sweep(spec, Path(out) / "run", quiet=True)
        timing = json.loads((res.run_dir / "timing.json").read_text())["chunks"][1:]
    return {"chunk_s": float(np.mean([t["seconds"] for t in timing])),
            "dispatch_s": float(np.mean([t["dispatch_s"] for t in timing])),
            "dispatch_max_s": float(np.max([t["dispatch_s"] for t in timing]))}  # fmt: skip


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--preset", default="bench_bandit")
    p.add_argument("--configs", type=int, default=8)
    p.add_argument("--seeds", type=int, default=4)
    p.add_argument("--axis", default=None)
    p.add_argument("--checkpoint-every", type=int, default=1000)
    p.add_argument("--chunks", type=int, default=20, help="steady chunks per pattern")
    p.add_argument("--every", type=int, default=10, help="N of async_get_every_N")
    p.add_argument("overrides", nargs="*", metavar="key=value")
    args = p.parse_args()
    presets.register_preset("bench_bandit", sweep_bench.BanditTrainer, replace=True)
    spec = sweep_bench._spec(args, parse_assignments(args.overrides))
    jax.block_until_ready(jnp.zeros(8) + 1.0)
    init, donate, keep, keys, hyper = _setup(spec)
    n = args.chunks
    out = {}
    patterns = ["block", "block_get", "async", "async_get_prev", "async_copy_get_prev",
                "async_get_every", "async_nodonate", "block"]  # fmt: skip
    for i, name in enumerate(patterns):
        prog = keep if name == "async_nodonate" else donate
        pattern = "async" if name == "async_nodonate" else name
        key = f"async_get_every_{args.every}" if name == "async_get_every" else name
        key = "block_again" if i == len(patterns) - 1 else key
        out[key] = _drive(pattern, init, prog, keys, hyper, n, args.every)
    out["launcher"] = _launcher(spec)
    base = min(out["block"]["chunk_s"], out["block_again"]["chunk_s"])
    for v in out.values():
        v["vs_block"] = round(v["chunk_s"] / base, 4)
        for k in ("chunk_s", "dispatch_s", "dispatch_max_s"):
            v[k] = round(v[k], 5)
    print(json.dumps({"benchmark": "dispatch", "device": str(jax.devices()[0]),
                      "device_kind": jax.devices()[0].device_kind, "preset": args.preset,
                      "runs": args.configs * args.seeds, "steady_chunks": n,
                      "patterns": out}, indent=1))  # fmt: skip


if __name__ == "__main__":
    main()
