"""Host time to trace and lower MJX programs with the physics trace cache on and off; JSON.

``sim/tracing.py``'s ``replayed`` caches the jaxprs of MJX's physics step and kinematics per
process, so a program that steps a scene already traced in this process binds the recorded
equations instead of running MJX's Python again. This script builds each program in one
process, alternating the cache off (``enabled[0] = False``) and warm (traced by an earlier
program of the same shapes), with JAX's own caches cleared before every build, and reports
``trace_lower_s`` of each build and whether the compiled programs' results are bit-identical.

Programs: ``step_<obs>`` (a jitted reset and two steps of the homing task in room8, 8 px
images: the smoke test's program), ``vmapped`` (8 robots' reset and 4 steps under ``vmap``) and
``dqn_chunk`` (init + one chunk of a small DQN homing trainer, its model closed over).

    python benchmarks/trace_cache.py [--repeats 3]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time

os.environ.setdefault("JAX_PLATFORMS", "cpu")

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from homing_jax.engine.loop import as_arrays  # noqa: E402
from homing_jax.experiments.homing.build import build_dqn_homing  # noqa: E402
from homing_jax.sim import tracing  # noqa: E402
from homing_jax.tasks.homing import make_homing  # noqa: E402


def _step_program(obs: str):
    env = make_homing("room8", obs=obs, image_px=8, max_steps=1, reward="simple")

    def run(key, hyper, model):
        k0, k1 = jax.random.split(key)
        state, ts0 = env.reset(k0, hyper, model)
        step = lambda s, k: env.step(k, s, jnp.int32(1), hyper, model)  # noqa: E731
        _, ts = jax.lax.scan(step, state, jax.random.split(k1))
        return ts0.obs, ts.obs

    return jax.jit(run), (jax.random.PRNGKey(0), env.default_hyper(), env.scene.mjx_model)


def _vmapped_program():
    env = make_homing("room8", obs="state", max_steps=3, reward="simple")
    h, m = env.default_hyper(), env.scene.mjx_model

    def one(k):
        s, _ = env.reset(k, h, m)
        step = lambda s, k: env.step(k, s, jnp.int32(1), h, m)  # noqa: E731
        return jax.lax.scan(step, s, jax.random.split(k, 4))[1].obs

    return jax.jit(jax.vmap(one)), (jax.random.split(jax.random.PRNGKey(1), 8),)


def _dqn_program():
    tr = build_dqn_homing(scene="room8", obs="state", reward="simple", n_envs=4,
                          steps_per_chunk=8, n_chunks=1, replay_size=64, batch_size=4,
                          learning_starts=4, network_kwargs={"hidden_sizes": (16,)})  # fmt: skip
    hyper = as_arrays(tr.default_hyper())

    def run(key, hyper):
        return tr.run_chunk(tr.init(key, hyper), hyper)[1]

    return jax.jit(run), (jax.random.PRNGKey(0), hyper)


PROGRAMS = {"step_lidar": lambda: _step_program("lidar"),
            "step_camera_lidar": lambda: _step_program("camera_lidar"),
            "vmapped": _vmapped_program, "dqn_chunk": _dqn_program}  # fmt: skip


def _build(name: str, cache_on: bool):
    tracing.enabled[0] = cache_on
    jax.clear_caches()
    try:
        fn, args = PROGRAMS[name]()
        t0 = time.perf_counter()
        lowered = fn.trace(*args).lower()
        dt = time.perf_counter() - t0
    finally:
        tracing.enabled[0] = True
    out = jax.device_get(lowered.compile()(*args))
    return dt, [np.asarray(x) for x in jax.tree.leaves(out)]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--repeats", type=int, default=3)
    a = p.parse_args()
    rows = {}
    for name in PROGRAMS:
        _build(name, True)  # fills the physics cache for this program's shapes
        on, off, same = [], [], True
        for _ in range(a.repeats):
            t_off, want = _build(name, False)
            t_on, got = _build(name, True)
            off.append(round(t_off, 2))
            on.append(round(t_on, 2))
            pairs = zip(got, want, strict=True)
            same &= all(np.array_equal(x, y, equal_nan=True) for x, y in pairs)
        rows[name] = {"trace_lower_s_off": off, "trace_lower_s_warm": on,
                      "median_ratio": round(statistics.median(on) / statistics.median(off), 2),
                      "bit_identical": bool(same)}  # fmt: skip
        print(json.dumps({name: rows[name]}), flush=True)
    device = platform.processor() or platform.machine()
    print(json.dumps({"device": device, "cores": os.cpu_count(), "jax": jax.__version__,
                      "programs": rows}))  # fmt: skip


if __name__ == "__main__":
    main()
