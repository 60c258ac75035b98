"""DSOM-Q throughput on the facing task: learner iterations/s against parallel agents (JSON).

Two measurements per agent count (agents = vmapped seeds, each its own learner):

* ``update``: the bare DSOM-Q update (``DSOMQ.update``) on transitions of the fixed sample set,
  ``lax.scan`` over ``--iterations`` steps;
* ``trainer``: ``FacingTrainer.run_chunk`` (``eval_every`` updates plus one evaluation of 42
  starts x 12 moves on the perception table), the unit the study and the sweep run.

Compile time is reported apart from the steady-state rate. ``--study`` instead times the whole
Fig. 4/5 study end to end (8 settings x ``--seeds`` runs x 20,000 iterations, one program)::

    .venv/bin/python benchmarks/dsom_q.py --agents 1 10 100 1000 10000
    .venv/bin/python benchmarks/dsom_q.py --study --seeds 100
"""

from __future__ import annotations

import sys

import homing_jax

homing_jax.import_mjx_quietly()  # mujoco.mjx prints import notes: keep the JSON on stdout clean

import argparse
import json
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from homing_jax.training.facing import build_trainer, scenario_hyper
from homing_jax.training.loop import as_arrays


def _timed(fn, *args):
    t = time.perf_counter()
    out = jax.block_until_ready(fn(*args))
    return out, time.perf_counter() - t


def bench_update(trainer, n_agents: int, iterations: int, repeats: int) -> dict:
    """Bare vmapped DSOM-Q updates on random samples of the fixed set."""
    learner, samples = trainer.learner, trainer.samples
    hyper = as_arrays(scenario_hyper("5").learner)
    n = samples.action.shape[0]

    def run(state, key):
        def body(s, k):
            tr = jax.tree.map(lambda x: x[jax.random.randint(k, (), 0, n)], samples)
            return learner.update(k, s, tr, hyper)[0], None

        return jax.lax.scan(body, state, jax.random.split(key, iterations))[0]

    keys = jax.random.split(jax.random.PRNGKey(0), n_agents)
    states = jax.jit(jax.vmap(lambda k: learner.init(k, hyper)))(keys)
    step = jax.jit(jax.vmap(run))
    t = time.perf_counter()
    compiled = step.lower(states, keys).compile()
    compile_s = time.perf_counter() - t
    states, _ = _timed(compiled, states, keys)  # warm-up
    times = [_timed(compiled, states, keys)[1] for _ in range(repeats)]
    return {"compile_s": compile_s, "rate": n_agents * iterations / float(np.median(times))}


def bench_trainer(trainer, n_agents: int, repeats: int) -> dict:
    """Vmapped ``run_chunk`` (updates + one evaluation)."""
    hyper = as_arrays(scenario_hyper("dev", 0.1, 0.01))
    keys = jax.random.split(jax.random.PRNGKey(0), n_agents)
    carry = jax.jit(jax.vmap(trainer.init, (0, None)))(keys, hyper)
    chunk = jax.jit(jax.vmap(trainer.run_chunk, (0, None)))
    t = time.perf_counter()
    compiled = chunk.lower(carry, hyper).compile()
    compile_s = time.perf_counter() - t
    times = []
    for _ in range(repeats + 1):
        (carry, _), dt = _timed(compiled, carry, hyper)
        times.append(dt)
    per_chunk = float(np.median(times[1:]))
    return {
        "compile_s": compile_s,
        "rate": n_agents * trainer.iterations_per_chunk / per_chunk,
        "chunk_s": per_chunk,
    }


def bench_study(seeds: int, regime: str) -> dict:
    """The whole study (train/run_facing_study.run_all), end to end."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "train"))
    from run_facing_study import run_all  # noqa: PLC0415 (a script, not a package)

    trainer = build_trainer(regime=regime)
    t = time.perf_counter()
    _, timing = run_all(trainer, seeds, 0.0)
    return {"wall_s": time.perf_counter() - t, **timing}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--agents", type=int, nargs="+", default=[1, 10, 100])
    ap.add_argument("--iterations", type=int, default=1000, help="updates per timed call")
    ap.add_argument("--regime", choices=("fixed", "online"), default="fixed")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--study", action="store_true", help="time the Fig. 4/5 study instead")
    ap.add_argument("--seeds", type=int, default=100, help="seeds per setting for --study")
    args = ap.parse_args()
    out = {"device": str(jax.devices()[0]), "backend": jax.default_backend()}
    if args.study:
        out.update(mode="study", seeds=args.seeds, regime=args.regime)
        out.update(bench_study(args.seeds, args.regime))
        print(json.dumps(out))
        return
    trainer = build_trainer(regime=args.regime, eval_every=args.iterations)
    if trainer.samples is None:  # online: the bare update still needs transitions
        trainer.samples = jax.tree.map(jnp.asarray, build_trainer(regime="fixed").samples)
    rows = []
    for n in args.agents:
        up = bench_update(trainer, n, args.iterations, args.repeats)
        tr = bench_trainer(trainer, n, args.repeats)
        rows.append({
            "agents": n,
            "update_compile_s": up["compile_s"],
            "update_iterations_per_s": up["rate"],
            "trainer_compile_s": tr["compile_s"],
            "trainer_iterations_per_s": tr["rate"],
            "trainer_chunk_s": tr["chunk_s"],
        })  # fmt: skip
    out.update(mode="throughput", regime=args.regime, iterations=args.iterations, rows=rows)
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
