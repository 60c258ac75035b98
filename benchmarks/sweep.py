"""Sweep launcher benchmark: (config x seed) runs trained per hour, and the launcher's overhead.

    python benchmarks/sweep.py --preset bench_bandit --configs 8 --seeds 4
    homing-jax bench sweep --preset dqn_homing --configs 4 --seeds 2 n_envs=16 n_chunks=5

Two ways to train the same runs on the same devices and sharding:

* ``launcher``: :func:`homing_jax.launch.sweep.run_sweep` (metrics to host every chunk,
  progress, checkpoints every ``--checkpoint-every`` chunks -- default: the library's cadence,
  the carry without its replay every chunk -- results files);
* ``direct``: the bare ``jax.jit(vmap(run_chunk), donate)`` loop, waiting on the device only.

``overhead = launcher steady chunk time / direct steady chunk time - 1`` (compile excluded on
both sides: the first chunk of each is left out); the target is < 5% when checkpoints are not
written every chunk of a tiny program. ``overhead_pct`` compares minima, ``mean_overhead_pct``
means (the launcher records short chunks in blocks, each chunk the block's mean period, so
its minimum is a block's mean: the means are the fairer comparison), ``median_overhead_pct``
medians. The two sides take turns ``--rounds`` times, in the
order launcher, direct, direct, launcher, ... (each compiles once), so that load from other
processes on a shared machine, and its drift, fall on both; steady times are minima over all
rounds. ``launcher_host_pct`` is the share of the launcher's steady chunk steps spent on the
host (metrics to host, checkpoints, bookkeeping: not waiting on the device), an overhead figure
that such load barely moves; ``launcher_dispatch_pct`` the share spent inside the chunk's
dispatch (near zero while dispatch is asynchronous; large when it waits for the device, so that
the host work no longer overlaps it); ``launcher_get_pct`` the share spent copying ready
metrics to the host (large if that copy queues behind the next chunk). ``total_overhead_pct``
compares the first round end to end (planning, tracing, compiling, every chunk, checkpoints and
result files against tracing, compiling and every chunk); ``launcher_phases_s`` splits the
launcher's side of it (setup: spec, plan, metric check; inputs; init with its compile, or the
restore; first chunk with its compile; checkpoints; finish: metrics files, summary, plots).
Matplotlib's first import on a machine (its font cache) is paid before timing and reported as
``matplotlib_first_import_s``. Prints one JSON object with the device named.
"""

from __future__ import annotations

import homing_jax

homing_jax.import_mjx_quietly()  # mujoco.mjx prints import notes: keep the JSON on stdout clean

import argparse
import json
import math
import statistics
import tempfile
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from homing_jax.cli import parse_assignments
from homing_jax.launch import presets, sweep


@struct.dataclass
class BanditHyper:
    lr: float = 0.1
    eps: float = 0.1


class BanditTrainer:
    """Self-contained epsilon-greedy bandit: a stand-in preset with no task or network."""

    name = "bench_bandit"
    primary_metric = "eval/score"

    def __init__(self, n_arms: int = 16, iterations_per_chunk: int = 2000, n_chunks: int = 20):
        self.n_arms, self.n_chunks = n_arms, n_chunks
        self.iterations_per_chunk = iterations_per_chunk
        self.means = jnp.linspace(0.0, 1.0, n_arms)

    def default_hyper(self) -> BanditHyper:
        return BanditHyper()

    def init(self, key, hyper):
        return {"q": jnp.zeros(self.n_arms), "key": key}

    def run_chunk(self, carry, hyper):
        def step(c, _):
            key, k1, k2, k3 = jax.random.split(c["key"], 4)
            rand = jax.random.randint(k2, (), 0, self.n_arms)
            arm = jnp.where(jax.random.uniform(k1) < hyper.eps, rand, c["q"].argmax())
            r = self.means[arm] + jax.random.normal(k3)
            return {"q": c["q"].at[arm].add(hyper.lr * (r - c["q"][arm])), "key": key}, None

        carry, _ = jax.lax.scan(step, carry, None, length=self.iterations_per_chunk)
        return carry, {"eval/score": self.means[carry["q"].argmax()][None]}

    def learner_state(self, carry):
        return {"q": carry["q"]}


def _spec(args, overrides: dict) -> dict:
    preset = presets.get_preset(args.preset)
    trainer, _ = preset.build(**overrides.split_overrides(overrides, preset, preset.build()[0])[0])
    leaves = overrides.hyper_leaves(trainer.default_hyper())
    key = args.axis or next((k for k in leaves if "lr" in k.split(".")[-1]), next(iter(leaves)))
    base = float(np.asarray(leaves[key]).mean()) or 1.0
    values = [float(v) for v in base * np.geomspace(0.5, 2.0, args.configs)]
    spec = {"name": "bench", "preset": args.preset, "seeds": args.seeds, "overrides": overrides,
            "axes": {"grid": {key: values}}}  # fmt: skip
    if args.checkpoint_every is not None:
        spec["checkpoint_every"] = args.checkpoint_every
    return spec


def _direct(spec: dict, programs: dict) -> tuple[float, list[float]]:
    groups, _ = sweep.plan(sweep.parse_spec(spec))
    g = groups[0]
    devices = jax.devices()
    mesh = jax.sharding.Mesh(np.array(devices), ("runs",))
    sharding = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("runs"))
    batches, size = sweep._batches(g, spec["seeds"], None, len(devices))
    keys, hyper = sweep._batch_inputs(g, batches[0], size, 0, sharding)
    t0 = time.perf_counter()
    if not programs:  # own jit objects (not the launcher's cache): this side compiles too
        programs["init"] = jax.jit(jax.vmap(g.trainer.init), out_shardings=sharding)
        programs["chunk"] = jax.jit(
            jax.vmap(g.trainer.run_chunk), donate_argnums=0, out_shardings=sharding
        )
    init, chunk = programs["init"], programs["chunk"]
    carry = init(keys, hyper)
    times = []
    for _ in range(g.trainer.n_chunks):
        carry, m = chunk(carry, hyper)
        jax.block_until_ready((carry, m))
        times.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
    return times[0], times[1:]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--preset", default="bench_bandit")
    p.add_argument("--configs", type=int, default=8)
    p.add_argument("--seeds", type=int, default=4)
    p.add_argument("--axis", default=None, help="hyper key to vary (default: first *lr* leaf)")
    p.add_argument("--checkpoint-every", type=int, default=None,
                   help="chunks between checkpoints (default: the library's)")  # fmt: skip
    p.add_argument("--rounds", type=int, default=2, help="launcher/direct turns (>= 1)")
    p.add_argument("overrides", nargs="*", metavar="key=value")
    args = p.parse_args()
    presets.register_preset("bench_bandit", BanditTrainer, replace=True)
    spec = _spec(args, parse_assignments(args.overrides))
    launcher, host, dispatch, get, direct, programs = [], [], [], [], [], {}
    jax.block_until_ready(jnp.zeros(8) + 1.0)  # backend start-up is paid by neither side
    # On a fresh machine the first matplotlib import builds its font cache (seconds): a one-off
    # per machine, not per sweep, so it is paid before timing and reported on its own.
    t0 = time.perf_counter()
    import matplotlib.font_manager  # noqa: F401

    mpl_first_import_s = time.perf_counter() - t0
    for r in range(args.rounds):
        if r % 2:  # direct first in odd rounds: a steady drift in load then favours neither
            first, rest = _direct(spec, programs)
        with tempfile.TemporaryDirectory() as out:
            t0 = time.perf_counter()
            res = sweep.run_sweep(spec, Path(out) / "run", quiet=True)
            round_s = time.perf_counter() - t0
            doc = json.loads((res.run_dir / "timing.json").read_text())
            timing = doc["chunks"]
        if r % 2 == 0:
            first, rest = _direct(spec, programs)
        launcher += [t["seconds"] for t in timing[1:]]
        host += [t.get("host_s", math.nan) for t in timing[1:]]
        dispatch += [t.get("dispatch_s", math.nan) for t in timing[1:]]
        get += [t.get("get_s", math.nan) for t in timing[1:]]
        direct += rest
        if r == 0:
            total_s, first_direct, direct_total_s = round_s, first, first + sum(rest)
            phases = {k: round(v, 3) for k, v in doc.get("phases", {}).items()}
            phases["first_chunk_s"] = round(timing[0]["seconds"], 3)
    n_runs = args.configs * args.seeds
    # Min over chunks: the machine is shared and noise only ever adds time.
    steady = min(launcher) if launcher else float("nan")
    steady_direct = min(direct) if direct else float("nan")
    n_steps = len(timing)
    print(json.dumps({
        "benchmark": "sweep", "device": str(jax.devices()[0]), "n_devices": len(jax.devices()),
        "preset": args.preset, "overrides": args.overrides, "configs": args.configs,
        "seeds": args.seeds, "batch": n_runs, "chunks": n_steps,
        "checkpoint_every": sweep.parse_spec(spec).checkpoint_every, "rounds": args.rounds,
        "compile_plus_first_chunk_s": round(first_direct, 3),
        "launcher_total_s": round(total_s, 3),
        "direct_total_s": round(direct_total_s, 3),
        "total_overhead_pct": round(100 * (total_s / direct_total_s - 1), 2),
        "launcher_phases_s": phases,
        "matplotlib_first_import_s": round(mpl_first_import_s, 3),
        "launcher_steady_chunk_s": round(steady, 5),
        "direct_steady_chunk_s": round(steady_direct, 5),
        "launcher_median_chunk_s": round(statistics.median(launcher or [math.nan]), 5),
        "direct_median_chunk_s": round(statistics.median(direct or [math.nan]), 5),
        "overhead_pct": round(100 * (steady / steady_direct - 1), 2),
        "mean_overhead_pct": round(
            100 * (statistics.mean(launcher) / statistics.mean(direct) - 1), 2
        ) if launcher and direct else math.nan,
        "median_overhead_pct": round(
            100 * (statistics.median(launcher) / statistics.median(direct) - 1), 2
        ) if launcher and direct else math.nan,
        "launcher_host_pct": round(100 * sum(host) / sum(launcher), 3) if launcher else math.nan,
        "launcher_dispatch_pct": round(100 * sum(dispatch) / sum(launcher), 3)
        if launcher else math.nan,
        "launcher_get_pct": round(100 * sum(get) / sum(launcher), 3) if launcher else math.nan,
        "launcher_chunk_s": [round(x, 4) for x in launcher],
        "direct_chunk_s": [round(x, 4) for x in direct],
        "runs_per_hour_total": round(n_runs * 3600 / total_s, 1),
        "runs_per_hour_steady": round(n_runs * 3600 / (steady * n_steps), 1),
    }, indent=1))  # fmt: skip


if __name__ == "__main__":
    main()
