"""Data of the facing study: the perception table and the fixed sample set, cached on disk.

The paper trains on one set of 2,000 transitions recorded once on the robot with a random
policy. :func:`collect_samples_mjx` records such a set in MJX (physics, camera, retina);
:func:`collect_samples_table` draws one from the table simulator (cheap, for tests). Both are
host-side helpers run once; :func:`cached_table` and :func:`cached_samples` keep the results in
``.npz`` files so a study on CPU does not re-render (``train/facing_cache/``); the table itself
is cached by ``tasks/facing_cache.py::cached_table``.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from homing_jax import resources
from homing_jax.io.checkpoint import savez_atomic
from homing_jax.tasks.facing import (
    RETINA5,
    FacingHyper,
    FacingTask,
    PerceptionTable,
    calibration,
    make_facing,
    task_hyper,
)
from homing_jax.tasks.facing_cache import CACHE_DIR, cached_table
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
        return (state, ts.obs), Transition(
            obs, a, ts.reward, ts.final_obs, ts.terminated, ts.truncated
        )

    state0, ts0 = env.reset(k_env, hyper)
    return jax.jit(lambda c, ks: jax.lax.scan(random_move, c, ks)[1])(
        (state0, ts0.obs), jax.random.split(k_run, n)
    )


def collect_samples_mjx(
    key: Array, task: FacingTask, hyper: FacingHyper, n: int = 2000, n_envs: int = 50
) -> Transition:
    """``n`` transitions of a uniform random policy in MJX (``n_envs`` robots in parallel).

    Host-side helper (jit inside); the set is made once and reused, as the paper's 2,000 samples
    recorded on the robot. ``key`` may be a stack of keys ``[sets, 2]``: then one compiled call
    records every set (leading axis ``sets``), each as a single key would.
    """
    model = task.scene.mjx_model
    n_moves = -(-n // n_envs)
    keys = jnp.asarray(key)
    single = keys.ndim == 1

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

    def one_set(k):
        return jax.vmap(robot_run)(jax.random.split(k, n_envs))

    out = jax.jit(jax.vmap(one_set))(keys[None] if single else keys)
    flat = jax.tree.map(lambda x: np.asarray(x).reshape((x.shape[0], -1) + x.shape[3:])[:, :n], out)
    sets = [
        Transition(**{f.name: getattr(flat, f.name)[i] for f in dataclasses.fields(Transition)})
        for i in range(keys.shape[0] if not single else 1)
    ]
    return sets[0] if single else sets


def collect_mjx_sets(seeds, calibration_name: str, n: int = 2000, cache_dir: Path = CACHE_DIR):
    """Record the MJX sets of ``seeds`` for a calibration in one compiled call and cache them
    under the names :func:`cached_samples` reads (5 stripes, and dims 0-2 as the 3-stripe
    set), as :func:`cached_samples` would one by one."""
    seeds = list(seeds)
    cal = calibration(calibration_name)
    keys = jnp.stack([jax.random.PRNGKey(s) for s in seeds])
    sets = collect_samples_mjx(
        keys, make_facing(cal.scene, retina=RETINA5), task_hyper(calibration_name), n
    )
    for seed, out in zip(seeds, sets, strict=True):
        _save(
            resources.cache_file(_sample_file("mjx", n, seed, 5, calibration_name), cache_dir), out
        )
        three = out.replace(obs=out.obs[:, :3], next_obs=out.next_obs[:, :3])
        _save(
            resources.cache_file(_sample_file("mjx", n, seed, 3, calibration_name), cache_dir),
            three,
        )
    return sets


def _sample_file(source: str, n: int, seed: int, stripes: int, cal_name: str | None) -> str:
    stem = "samples" if stripes == 3 else "samples5"
    if cal_name is None:  # the sets of the earlier calibrations (facing_arena, 10 % noise)
        return f"{stem}_{source}_{n}_seed{seed}.npz"
    cal = calibration(cal_name)
    tag = f"{cal.scene}_w{cal.train_noise_w:g}_t{cal.threshold:g}"
    return f"{stem}_{tag}_{source}_{n}_seed{seed}.npz"


def cached_samples(
    source: str = "mjx",
    n: int = 2000,
    seed: int = 0,
    cache_dir: Path = CACHE_DIR,
    stripes: int = 3,
    calibration_name: str | None = None,
) -> Transition:
    """The fixed sample set (``source`` ``"mjx"`` or ``"table"``), collected once and cached.

    ``stripes=5`` records the 5-stripe retina (``tasks.facing.RETINA5``; files
    ``samples5_...``) with the same seed, hence the same random actions: its dims 0-2 are the
    3-stripe set's observations (bit for bit on the table; in MJX as far as the renders agree).

    ``calibration_name``: None -- the sets of the earlier calibrations (``facing_arena``,
    10 % turn noise, files ``samples[5]_<source>_<n>_seed<k>.npz``); a name -- sets recorded as
    that calibration's robot makes them (its scene, threshold and ``train_noise_w``: random
    actions, a new random yaw after a reward or ``max_steps`` moves), files
    ``samples[5]_<scene>_w<noise>_t<threshold>_...``. Such an MJX set is always recorded with
    5 stripes and its 3-stripe file is dims 0-2 of it (the same robot, one collection).
    """
    if source not in ("mjx", "table"):
        raise ValueError(f"source must be 'mjx' or 'table', got {source!r}")
    if stripes not in (3, 5):
        raise ValueError(f"stripes must be 3 or 5, got {stripes}")
    path = resources.cache_file(_sample_file(source, n, seed, stripes, calibration_name), cache_dir)
    if path.is_file() and (cached := _load_samples(path)) is not None:
        return cached
    key = jax.random.PRNGKey(seed)
    if calibration_name is None:
        scene, hyper = "facing_arena", task_hyper("paper2")
    else:
        scene, hyper = calibration(calibration_name).scene, task_hyper(calibration_name)
    if source == "mjx" and calibration_name is not None:
        out = collect_samples_mjx(key, make_facing(scene, retina=RETINA5), hyper, n)
        out = jax.tree.map(np.asarray, out)
        _save(
            resources.cache_file(_sample_file(source, n, seed, 5, calibration_name), cache_dir), out
        )
        three = out.replace(obs=out.obs[:, :3], next_obs=out.next_obs[:, :3])
        _save(
            resources.cache_file(_sample_file(source, n, seed, 3, calibration_name), cache_dir),
            three,
        )
        return out if stripes == 5 else three
    if source == "mjx":
        task = make_facing(scene) if stripes == 3 else make_facing(scene, retina=RETINA5)
        out = collect_samples_mjx(key, task, hyper, n)
    else:
        table = cached_table(cache_dir=cache_dir, stripes=stripes, scene=scene)
        out = collect_samples_table(key, table, hyper, n)
    out = jax.tree.map(np.asarray, out)
    _save(path, out)
    return out


def _load_samples(path: Path) -> Transition | None:
    """The sample set cached at ``path``, or None when the file is damaged (truncated, not an
    ``.npz``, fields missing): one line on stderr names it, and the caller records the set
    again (writing it atomically over the damaged file, or naming why it cannot)."""
    import sys
    import zipfile

    fields = [f.name for f in dataclasses.fields(Transition)]
    try:
        with np.load(path) as z:
            missing = [k for k in fields if k not in z.files]
            if missing:
                raise ValueError(f"no {', '.join(missing)}")
            return Transition(**{k: z[k] for k in fields})
    except (OSError, EOFError, ValueError, KeyError, zipfile.BadZipFile) as e:
        why = " ".join(str(e).split()) or type(e).__name__
        print(f"homing-jax: {path}: damaged sample cache ({why}); recording the set again",
              file=sys.stderr, flush=True)  # fmt: skip
        return None


def _save(path: Path, out: Transition) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    savez_atomic(path, **{f.name: getattr(out, f.name) for f in dataclasses.fields(Transition)})
