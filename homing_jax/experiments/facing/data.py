"""Data of the facing study: the perception table and the fixed sample set, cached on disk.

The paper trains on one set of 2,000 transitions recorded once on the robot ("the same set of
2,000 samples generated on the robot"); it does not say how the robot chose its moves while
recording. Which policy recorded a set is a declared setting, ``collect``
(:data:`COLLECT_POLICIES`):

* ``"uniform"`` -- a uniformly random action of the 5 (the project's first reading);
* ``"rule"`` -- the paper's epsilon-greedy behaviour policy (``eps_pi`` = :data:`COLLECT_EPS`,
  0.25) around the best hand-made 5-action rule (``rule5``, ``slow_below`` 0.65: stop when the
  reward test passes, turn toward the brighter side stripe, slowly near the centre);
* ``"learner"`` -- the learner's own epsilon-greedy 0.25 acting while the set is recorded: a
  DSOM-Q at the paper's parameters (5 actions, eps_L 0.1) learns online from each move it makes,
  and the recorded moves are then frozen and reused like any other set.

The policies themselves are built in ``experiments/facing/collect.py`` (they read the hand-made
rule and the learner); here a policy is a :class:`Collector`.
:func:`collect_samples_mjx` records a set in MJX (physics, camera, retina);
:func:`collect_samples_table` on the table simulator. Both are host-side helpers run once;
:func:`cached_table` and :func:`cached_samples` keep the results in
``.npz`` files so a study on CPU does not re-render (``train/facing_cache/``); the table itself
is cached by ``experiments/facing/cache.py::cached_table``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from homing_jax import resources
from homing_jax.experiments.facing.cache import CACHE_DIR, cached_table
from homing_jax.experiments.facing.table import FacingTableEnv, FacingTableStatic
from homing_jax.io.checkpoint import savez_atomic
from homing_jax.tasks.facing import (
    RETINA5,
    FacingHyper,
    FacingTask,
    PerceptionTable,
    calibration,
    make_facing,
    reward_of,
    task_hyper,
)
from homing_jax.types import Transition

Array = jax.Array

COLLECT_POLICIES = ("uniform", "rule", "learner")
# The sets' default recording policy (docs/facing.md, "How the sample set is recorded"): the
# reading of the paper under which its account holds together, chosen by the measured study.
DEFAULT_COLLECT = "rule"


class Collector(NamedTuple):
    """A recording policy: ``init(key) -> state``, ``act(key, state, obs) -> action`` (int32),
    ``observe(key, state, transition) -> state`` (what it learns from its own move). The named
    policies are built by ``experiments/facing/collect.py::collector`` (they read the hand-made
    rule and the learner, which this layer does not import)."""

    init: Callable[[Array], Any]
    act: Callable[[Array, Any, Array], Array]
    observe: Callable[[Array, Any, Transition], Any]


def collect_samples_table(
    key: Array,
    table: PerceptionTable,
    hyper: FacingHyper,
    n: int = 2000,
    max_moves: int = 12,
    collector: Collector | None = None,
) -> Transition:
    """``n`` consecutive transitions of one robot on the table simulator, its moves chosen by
    ``collector`` (None: a uniform random action, as the first sets were drawn)."""
    env = FacingTableEnv(table, FacingTableStatic(max_steps=max_moves))
    k_env, k_run = jax.random.split(key)
    if collector is not None:
        return _collect_table_policy(key, env, hyper, n, collector)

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


def _collect_table_policy(key, env, hyper, n, pol: Collector) -> Transition:
    """One robot, ``n`` moves chosen (and, for a learner, learned from) by ``pol``."""
    k_env, k_pol, k_run = jax.random.split(key, 3)

    def move(c, k):
        state, obs, ps = c
        k_a, k_s, k_o = jax.random.split(k, 3)
        a = pol.act(k_a, ps, obs)
        state, ts = env.step(k_s, state, a, hyper)
        tr = Transition(obs, a, ts.reward, ts.final_obs, ts.terminated, ts.truncated)
        return (state, ts.obs, pol.observe(k_o, ps, tr)), tr

    def run(k_env, k_pol, ks):
        state0, ts0 = env.reset(k_env, hyper)
        return jax.lax.scan(move, (state0, ts0.obs, pol.init(k_pol)), ks)[1]

    return jax.jit(run)(k_env, k_pol, jax.random.split(k_run, n))


def collect_samples_mjx(
    key: Array,
    task: FacingTask,
    hyper: FacingHyper,
    n: int = 2000,
    n_envs: int = 50,
    collector: Collector | None = None,
) -> Transition:
    """``n`` transitions in MJX (``n_envs`` robots in parallel), moves chosen by ``collector``
    (None: uniform random actions).

    Host-side helper (jit inside); the set is made once and reused, as the paper's 2,000 samples
    recorded on the robot. ``key`` may be a stack of keys ``[sets, 2]``: then one compiled call
    records every set (leading axis ``sets``), each as a single key would. A collector drives all
    ``n_envs`` robots in lock step and (a learner) learns from their moves in robot order after
    every round of moves.
    """
    model = task.scene.mjx_model
    n_moves = -(-n // n_envs)
    keys = jnp.asarray(key)
    single = keys.ndim == 1
    if collector is not None:
        return _collect_mjx_policy(keys, single, task, hyper, n, n_envs, collector)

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

    return _sets(jax.jit(jax.vmap(one_set))(keys[None] if single else keys), n, single)


def _sets(out, n: int, single: bool):
    """Per-set ``Transition``s of the first ``n`` recorded moves from ``[sets, robots, moves,
    ...]`` arrays (robot-major), or the one set when ``single``."""
    flat = jax.tree.map(lambda x: np.asarray(x).reshape((x.shape[0], -1) + x.shape[3:])[:, :n], out)
    sets = [
        Transition(**{f.name: getattr(flat, f.name)[i] for f in dataclasses.fields(Transition)})
        for i in range(flat.obs.shape[0])
    ]
    return sets[0] if single else sets


def _collect_mjx_policy(keys, single, task, hyper, n, n_envs, pol: Collector):
    """MJX robots in lock step (a round of moves, vmapped), one shared recording policy."""
    model = task.scene.mjx_model
    n_moves = -(-n // n_envs)

    def one_set(k):
        k_env, k_pol, k_run = jax.random.split(k, 3)
        env0, ts0 = jax.vmap(lambda kk: task.reset(kk, hyper, model))(
            jax.random.split(k_env, n_envs)
        )

        def round_(c, k):
            env, obs, ps = c
            k_a, k_s, k_o = jax.random.split(k, 3)
            a = jax.vmap(pol.act, (0, None, 0))(jax.random.split(k_a, n_envs), ps, obs)
            step = jax.vmap(lambda kk, e, aa: task.step(kk, e, aa, hyper, model))
            env, ts = step(jax.random.split(k_s, n_envs), env, a)
            tr = Transition(obs, a, ts.reward, ts.final_obs, ts.terminated, ts.truncated)

            def learn(p, xs):
                kk, t = xs
                return pol.observe(kk, p, t), None

            ps = jax.lax.scan(learn, ps, (jax.random.split(k_o, n_envs), tr))[0]
            return (env, ts.obs, ps), tr

        init = (env0, ts0.obs, pol.init(k_pol))
        out = jax.lax.scan(round_, init, jax.random.split(k_run, n_moves))[1]
        # [moves, robots, ...] -> robot-major like the uniform collection: [robots, moves, ...]
        return jax.tree.map(lambda x: jnp.swapaxes(x, 0, 1), out)

    return _sets(jax.jit(jax.vmap(one_set))(keys[None] if single else keys), n, single)


def collect_mjx_sets(
    seeds,
    calibration_name: str,
    n: int = 2000,
    cache_dir: Path = CACHE_DIR,
    collect: str = "uniform",
    collector: Collector | None = None,
):
    """Record the MJX sets of ``seeds`` for a calibration in one compiled call and cache them
    under the names :func:`cached_samples` reads (5 stripes, and dims 0-2 as the 3-stripe
    set), as :func:`cached_samples` would one by one; ``collect``: the recording policy's name
    (the files'), ``collector`` the policy itself (None: uniform)."""
    seeds = list(seeds)
    cal = calibration(calibration_name)
    keys = jnp.stack([jax.random.PRNGKey(s) for s in seeds])
    sets = collect_samples_mjx(
        keys,
        make_facing(cal.scene, retina=RETINA5),
        task_hyper(calibration_name),
        n,
        collector=collector,
    )
    for seed, out in zip(seeds, sets, strict=True):
        for stripes in (5, 3):
            name = _sample_file("mjx", n, seed, stripes, calibration_name, collect)
            three = out.replace(obs=out.obs[:, :3], next_obs=out.next_obs[:, :3])
            sub = out if stripes == 5 else three
            _save(resources.cache_file(name, cache_dir), sub)
    return sets


def _sample_file(
    source: str, n: int, seed: int, stripes: int, cal_name: str | None, collect: str = "uniform"
) -> str:
    stem = "samples" if stripes == 3 else "samples5"
    if cal_name is None:  # the sets of the earlier calibrations (facing_arena, 10 % noise)
        if collect != "uniform":
            raise ValueError(
                f"collect={collect!r}: the earlier calibrations' sets were recorded uniformly "
                "only; name a calibration (calibration_name) to record with another policy"
            )
        return f"{stem}_{source}_{n}_seed{seed}.npz"
    cal = calibration(cal_name)
    tag = f"{cal.scene}_w{cal.train_noise_w:g}_t{cal.threshold:g}"
    pol = "" if collect == "uniform" else f"_{collect}"  # uniform keeps the first sets' names
    return f"{stem}_{tag}{pol}_{source}_{n}_seed{seed}.npz"


def rewarded_count(samples: Transition, threshold: float) -> int:
    """Rewarded transitions of a set under ``threshold`` (stops the reward test passes)."""
    return int(
        np.sum(
            np.asarray(
                reward_of(jnp.asarray(samples.next_obs), jnp.asarray(samples.action), threshold)
            )
        )
    )


def cached_samples(
    source: str = "mjx",
    n: int = 2000,
    seed: int = 0,
    cache_dir: Path = CACHE_DIR,
    stripes: int = 3,
    calibration_name: str | None = None,
    collect: str = "uniform",
    collector: Collector | None = None,
) -> Transition:
    """The fixed sample set (``source`` ``"mjx"`` or ``"table"``), collected once and cached.

    ``collect``: the recording policy's name (:data:`COLLECT_POLICIES`; files of a policy other
    than ``"uniform"`` carry it, ``samples_<calibration tag>_<policy>_<source>_...``);
    ``collector``: that policy, needed only to record a missing set of a policy other than
    uniform (``experiments/facing/collect.py::sample_set`` passes it).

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
    if collect not in COLLECT_POLICIES:
        raise ValueError(f"collect must be one of {COLLECT_POLICIES}, got {collect!r}")
    name = _sample_file(source, n, seed, stripes, calibration_name, collect)
    path = resources.cache_file(name, cache_dir)
    if path.is_file() and (cached := _load_samples(path)) is not None:
        return cached
    if collect != "uniform" and collector is None:
        raise ValueError(
            f"{name}: a '{collect}' set is recorded by its policy; call "
            "experiments.facing.collect.sample_set (or pass collector=)"
        )
    key = jax.random.PRNGKey(seed)
    if calibration_name is None:
        scene, hyper = "facing_arena", task_hyper("paper2")
    else:
        scene, hyper = calibration(calibration_name).scene, task_hyper(calibration_name)
    if source == "mjx" and calibration_name is not None:
        out = collect_samples_mjx(
            key, make_facing(scene, retina=RETINA5), hyper, n, collector=collector
        )
        out = jax.tree.map(np.asarray, out)
        three = out.replace(obs=out.obs[:, :3], next_obs=out.next_obs[:, :3])
        for k, sub in ((5, out), (3, three)):
            f = _sample_file(source, n, seed, k, calibration_name, collect)
            _save(resources.cache_file(f, cache_dir), sub)
        return out if stripes == 5 else three
    if source == "mjx":
        task = make_facing(scene) if stripes == 3 else make_facing(scene, retina=RETINA5)
        out = collect_samples_mjx(key, task, hyper, n)
    else:
        table = cached_table(cache_dir=cache_dir, stripes=stripes, scene=scene)
        out = collect_samples_table(key, table, hyper, n, collector=collector)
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
        print(
            f"homing-jax: {path}: damaged sample cache ({why}); recording the set again",
            file=sys.stderr,
            flush=True,
        )
        return None


def _save(path: Path, out: Transition) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    savez_atomic(path, **{f.name: getattr(out, f.name) for f in dataclasses.fields(Transition)})
