"""Physics and env throughput of the batched MJX robot against n_envs.

Prints one JSON object: device, and per (variant, n_envs) the compile time and the
steady-state physics steps/s (``mjx.step`` calls per second summed over envs) and agent
steps/s (moves per second: full ``env.step`` with reward, autoreset and the state observation).
Variants: ``pairs`` (explicit contact pairs, broad phase off, iterations=2 / ls_iterations=4:
what the scenes use) and ``default`` (contype filtering, MuJoCo's default 100 / 50 solver
iterations), the baseline; the ratio is reported per n_envs.

    python benchmarks/env_step.py                      # CPU, small batches
    python benchmarks/env_step.py --n-envs 1024 4096 16384 --steps 20   # GPU
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import homing_jax

homing_jax.import_mjx_quietly()  # mujoco.mjx prints import notes: keep the JSON on stdout clean

import jax
import jax.numpy as jnp
from mujoco import mjx


def _time(fn, *args, repeats=2):
    t0 = time.perf_counter()
    jax.block_until_ready(fn(*args))
    compile_s = time.perf_counter() - t0
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(*args))
        best = min(best, time.perf_counter() - t0)
    return compile_s, best


def bench(scene: str, variant: str, n_envs: int, steps: int) -> dict:
    from homing_jax.tasks.homing import make_homing

    env = make_homing(scene, contact=variant, reward="simple", obs="state", max_steps=100)
    hyper, model = env.default_hyper(), env.scene.mjx_model
    n = n_envs

    def agent_loop(key):
        state, _ = jax.vmap(env.reset, (0, None, None))(jax.random.split(key, n), hyper, model)

        def body(state, k):
            ka, ks = jax.random.split(k)
            a = jax.random.randint(ka, (n,), 0, env.num_actions)
            state, ts = jax.vmap(env.step, (0, 0, 0, None, None))(
                jax.random.split(ks, n), state, a, hyper, model
            )
            return state, ts.reward.mean()

        return jax.lax.scan(body, state, jax.random.split(key, steps))[1]

    def physics_loop(key):
        state, _ = jax.vmap(env.reset, (0, None, None))(jax.random.split(key, n), hyper, model)
        data = state.data.replace(ctrl=state.data.ctrl + 5.0)  # drive forward-ish

        def body(d, _):
            d = jax.vmap(lambda x: mjx.step(model, x))(d)
            return d, d.qpos[:, 0].mean()

        return jax.lax.scan(body, data, None, length=steps * env.static.drive.substeps)[1]

    substeps = env.static.drive.substeps
    c_a, t_a = _time(jax.jit(agent_loop), jax.random.PRNGKey(0))
    c_p, t_p = _time(jax.jit(physics_loop), jax.random.PRNGKey(0))
    return {
        "variant": variant,
        "n_envs": n,
        "agent_steps": steps,
        "substeps": substeps,
        "compile_s_agent": round(c_a, 2),
        "compile_s_physics": round(c_p, 2),
        "agent_steps_per_s": round(n * steps / t_a, 1),
        "physics_steps_per_s_in_env": round(n * steps * substeps / t_a, 1),
        "physics_steps_per_s": round(n * steps * substeps / t_p, 1),
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scene", default="room10_partitions")
    p.add_argument("--n-envs", type=int, nargs="+", default=[16, 64])
    p.add_argument("--steps", type=int, default=4, help="agent steps (moves) per timing")
    p.add_argument("--variants", nargs="+", default=["pairs", "default"])
    args = p.parse_args()
    rows = []
    for n in args.n_envs:
        for v in args.variants:  # progress on stderr; stdout holds the JSON alone
            print(f"compiling and timing {v} contacts, {n} robots ...", file=sys.stderr, flush=True)
            rows.append(bench(args.scene, v, n, args.steps))
    ratio = {}
    for n in args.n_envs:
        r = {row["variant"]: row for row in rows if row["n_envs"] == n}
        if "pairs" in r and "default" in r:
            ratio[str(n)] = round(
                r["pairs"]["physics_steps_per_s"] / r["default"]["physics_steps_per_s"], 2
            )
    dev = jax.devices()[0]
    print(
        json.dumps(
            {
                "benchmark": "env_step",
                "scene": args.scene,
                "device": f"{dev.platform}:{dev.device_kind}",
                "results": rows,
                "physics_ratio_pairs_over_default": ratio,
            },
            indent=1,
        )
    )


if __name__ == "__main__":
    jnp.zeros(())  # initialise the backend before timing
    main()
