"""Data of the facing study: the perception table and the fixed sample set, cached on disk.

The paper trains on one set of 2,000 transitions recorded once on the robot with a random
policy. :func:`collect_samples_mjx` records such a set in MJX (physics, camera, retina);
:func:`collect_samples_table` draws one from the table simulator (cheap, for tests). Both are
host-side helpers run once; :func:`cached_table` and :func:`cached_samples` keep the results in
``.npz`` files so a study on CPU does not re-render (``train/facing_cache/``); the table itself
is cached by ``tasks/facing.py::cached_table``.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import jax
import numpy as np

from homing_jax import resources
from homing_jax.io.checkpoint import savez_atomic
from homing_jax.tasks.facing import (
    CACHE_DIR,
    RETINA5,
    FacingHyper,
    FacingTask,
    PerceptionTable,
    cached_table,
    make_facing,
)
from homing_jax.tasks.facing_table import FacingTableEnv, FacingTableStatic
from homing_jax.types import Transition

Array = jax.Array


def collect_samples_table(
    key: Array, table: PerceptionTable, hyper: FacingHyper, n: int = 2000, max_moves: int = 12
) -> Transition:
    """``n`` transitions of a uniform random 5-action policy on the table simulator."""
    env = FacingTableEnv(table, FacingTableStatic(max_steps=max_moves))
    k_env, k_run = jax.random.split(key)

    def random_move(c, k):
        state, obs = c
        k_a, k_s = jax.random.split(k)
        a = jax.random.randint(k_a, (), 0, env.num_actions)
        state, ts = env.step(k_s, state, a, hyper)
        return (state, ts.obs), Transition(obs, a, ts.reward, ts.final_obs, ts.terminated,
                                           ts.truncated)  # fmt: skip

    state0, ts0 = env.reset(k_env, hyper)
    return jax.jit(lambda c, ks: jax.lax.scan(random_move, c, ks)[1])(
        (state0, ts0.obs), jax.random.split(k_run, n)
    )


def collect_samples_mjx(
    key: Array, task: FacingTask, hyper: FacingHyper, n: int = 2000, n_envs: int = 50
) -> Transition:
    """``n`` transitions of a uniform random policy in MJX (``n_envs`` robots in parallel).

    Host-side helper (jit inside); the set is made once and reused, as the paper's 2,000 samples
    recorded on the robot.
    """
    model = task.scene.mjx_model
    n_moves = -(-n // n_envs)

    def robot_run(k):
        k0, k_run = jax.random.split(k)
        env0, ts0 = task.reset(k0, hyper, model)

        def random_move(c, k):
            env, obs = c
            k_a, k_s = jax.random.split(k)
            a = jax.random.randint(k_a, (), 0, task.num_actions)
            env, ts = task.step(k_s, env, a, hyper, model)
            tr = Transition(obs, a, ts.reward, ts.final_obs, ts.terminated, ts.truncated)
            return (env, ts.obs), tr

        return jax.lax.scan(random_move, (env0, ts0.obs), jax.random.split(k_run, n_moves))[1]

    out = jax.jit(jax.vmap(robot_run))(jax.random.split(key, n_envs))
    flat = jax.tree.map(lambda x: np.asarray(x).reshape((-1,) + x.shape[2:])[:n], out)
    return Transition(**{f.name: getattr(flat, f.name) for f in dataclasses.fields(Transition)})


def cached_samples(
    source: str = "mjx", n: int = 2000, seed: int = 0, cache_dir: Path = CACHE_DIR,
    stripes: int = 3,
) -> Transition:  # fmt: skip
    """The fixed sample set (``source`` ``"mjx"`` or ``"table"``), collected once and cached.

    ``stripes=5`` records the 5-stripe retina (``tasks.facing.RETINA5``; files
    ``samples5_...``) with the same seed, hence the same random actions: its dims 0-2 are the
    3-stripe set's observations (bit for bit on the table; in MJX as far as the renders agree).
    """
    if source not in ("mjx", "table"):
        raise ValueError(f"source must be 'mjx' or 'table', got {source!r}")
    if stripes not in (3, 5):
        raise ValueError(f"stripes must be 3 or 5, got {stripes}")
    stem = "samples" if stripes == 3 else "samples5"
    path = resources.cache_file(f"{stem}_{source}_{n}_seed{seed}.npz", cache_dir)
    if path.is_file():
        with np.load(path) as z:
            return Transition(**{k: z[k] for k in z.files})
    key = jax.random.PRNGKey(seed)
    hyper = FacingHyper()
    if source == "mjx":
        task = make_facing() if stripes == 3 else make_facing(retina=RETINA5)
        out = collect_samples_mjx(key, task, hyper, n)
    else:
        table = cached_table(cache_dir=cache_dir, stripes=stripes)
        out = collect_samples_table(key, table, hyper, n)
    out = jax.tree.map(np.asarray, out)
    path.parent.mkdir(parents=True, exist_ok=True)
    savez_atomic(path, **{f.name: getattr(out, f.name) for f in dataclasses.fields(Transition)})
    return out
