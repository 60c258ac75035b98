"""DSOM-Q throughput on the facing task: learner iterations/s against parallel agents (JSON).

Two measurements per agent count (agents = vmapped seeds, each its own learner):

* ``update``: the bare DSOM-Q update (``DSOMQ.update``) on transitions of the fixed sample set,
  ``lax.scan`` over ``--iterations`` steps;
* ``trainer``: the generic trainer's ``run_chunk`` of ``build_facing`` (``eval_every``
  updates plus one evaluation of 42 starts x 12 moves on the perception table), the unit the
  study and the sweep run.

Compile time is reported apart from the steady-state rate. ``--study`` instead times the whole
Fig. 4/5 study end to end through the sweep launcher (``homing_jax.sweep``: preset ``facing``,
the 8 ``PAPER_SETTINGS`` as ``[[axes.cases]]`` x ``--seeds`` runs x ``--n-iterations``
iterations, one static group, one program) and reports the launcher's phases from the run
directory's ``timing.json``::

    .venv/bin/python benchmarks/dsom_q.py --agents 1 10 100 1000 10000
    .venv/bin/python benchmarks/dsom_q.py --study --seeds 100
    .venv/bin/python benchmarks/dsom_q.py --study --seeds 2 --n-iterations 200 --eval-every 100
"""

from __future__ import annotations

import homing_jax

homing_jax.import_mjx_quietly()  # mujoco.mjx prints import notes: keep the JSON on stdout clean

import argparse
import json
import math
import tempfile
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from homing_jax.engine.loop import as_arrays
from homing_jax.experiments.facing.build import build_facing, facing_hyper, scenario_hyper
from homing_jax.experiments.facing.presets import PAPER_SETTINGS, scenario_overrides


def _timed(fn, *args):
    t = time.perf_counter()
    out = jax.block_until_ready(fn(*args))
    return out, time.perf_counter() - t


def bench_update(trainer, samples, n_agents: int, iterations: int, repeats: int) -> dict:
    """Bare vmapped DSOM-Q updates on random samples of the fixed set."""
    learner = trainer.learner
    hyper = as_arrays(scenario_hyper("5"))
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
    hyper = as_arrays(facing_hyper(trainer, scenario="dev", eps_l=0.1, eps_l_after=0.01))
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


# The 3-action settings never grow (n_b = inf), but hyper overrides must be finite: any n_b
# above the run's last iteration is the same program and the same run.
NEVER_N_B = 1e9


def study_spec(seeds: int, regime: str, n_iterations: int, eval_every: int) -> dict:
    """The Fig. 4/5 study as one sweep spec: the 8 paper settings as cases x ``seeds``."""
    cases = []
    for name in PAPER_SETTINGS:
        ov = scenario_overrides(name)
        if not math.isfinite(ov["learner.n_b"]):
            ov["learner.n_b"] = max(NEVER_N_B, 2.0 * n_iterations)
        cases.append({"case": name, **ov})
    return {
        "name": "facing_study",
        "preset": "facing",
        "seeds": seeds,
        "primary_metric": "eval/success",
        "overrides": {"regime": regime, "n_iterations": n_iterations, "eval_every": eval_every},
        "axes": {"cases": cases},
    }


def bench_study(seeds: int, regime: str, n_iterations: int, eval_every: int) -> dict:
    """The whole study through the launcher, end to end (plan, compile, chunks, files)."""
    spec = study_spec(seeds, regime, n_iterations, eval_every)
    with tempfile.TemporaryDirectory() as out:
        t = time.perf_counter()
        res = homing_jax.sweep(spec, Path(out) / "run", quiet=True)
        wall_s = time.perf_counter() - t
        doc = json.loads((res.run_dir / "timing.json").read_text())
        levels = {str(r.get("case", r["config_id"])): r["level"] for r in res.summary}
    chunks = doc.get("chunks", [])
    steady = [c["seconds"] for c in chunks[1:]]
    runs = len(PAPER_SETTINGS) * seeds
    steady_s = float(sum(steady))
    return {
        "runs": runs,
        "n_iterations": n_iterations,
        "wall_s": round(wall_s, 3),
        "launcher_phases_s": {k: round(v, 3) for k, v in doc.get("phases", {}).items()},
        "first_chunk_s_incl_compile": round(chunks[0]["seconds"], 3) if chunks else None,
        "steady_chunk_s": round(float(np.median(steady)), 5) if steady else None,
        "chunks": len(chunks),
        "iterations_per_s_after_compile": round(
            runs * eval_every * len(steady) / steady_s, 1
        ) if steady_s > 0 else None,
        "eval_success_level": {k: round(float(v), 4) for k, v in levels.items()},
        # homing_jax.sweep turns on the persistent compile cache (HOMING_JAX_NO_CACHE=1: off);
        # a rerun then loads the program instead of compiling it
        "compile_cache": jax.config.jax_compilation_cache_dir or None,
    }  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--agents", type=int, nargs="+", default=[1, 10, 100])
    ap.add_argument("--iterations", type=int, default=1000, help="updates per timed call")
    ap.add_argument("--regime", choices=("fixed", "online"), default="fixed")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--study", action="store_true", help="time the Fig. 4/5 study instead")
    ap.add_argument("--seeds", type=int, default=100, help="seeds per setting for --study")
    ap.add_argument("--n-iterations", type=int, default=20_000, help="iterations per run (study)")
    ap.add_argument("--eval-every", type=int, default=1000, help="iterations per chunk (study)")
    args = ap.parse_args()
    out = {"device": str(jax.devices()[0]), "backend": jax.default_backend()}
    if args.study:
        out.update(mode="study", seeds=args.seeds, regime=args.regime)
        out.update(bench_study(args.seeds, args.regime, args.n_iterations, args.eval_every))
        print(json.dumps(out))
        return
    trainer = build_facing(
        regime=args.regime, eval_every=args.iterations, n_iterations=args.iterations
    )
    fixed = trainer if trainer.dataset is not None else build_facing(regime="fixed")
    # the first fixed set, [N, ...] (online: the bare update still needs transitions)
    samples = jax.tree.map(lambda x: jnp.asarray(x[0]), fixed.dataset.data)
    rows = []
    for n in args.agents:
        up = bench_update(trainer, samples, n, args.iterations, args.repeats)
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
