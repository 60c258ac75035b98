"""Helpers of the trainer's learner updates: scalar metrics and scanned update loops."""

from __future__ import annotations

import jax
import jax.numpy as jnp

Array = jax.Array


def scalars(m: dict) -> dict[str, Array]:
    """The learner's scalar metrics as float32 (its own ``lr`` is the carry's)."""
    return {k: jnp.asarray(v, jnp.float32) for k, v in m.items() if jnp.ndim(v) == 0 and k != "lr"}


def scan_updates(one, learner, key, n: int):
    """``n`` applications of ``one`` (a scan body); with ``n == 0`` zero-length metrics of the
    same names, found by tracing one abstract update."""
    if n == 0:
        _, shapes = jax.eval_shape(one, learner, key)
        return learner, jax.tree.map(lambda s: jnp.zeros((0, *s.shape), s.dtype), shapes)
    return jax.lax.scan(one, learner, jax.random.split(key, n))


def learn_online(learner_impl, static, learner, tr, valid, hyper, key):
    """An online learner's updates of one move: ``static.updates_per_step`` sweeps of one
    update per robot's fresh transition, in robot order, skipping non-transitions (``valid``
    false: autoreset calls, or a run that is not learning)."""

    def one(ls, xs):
        k, t, ok = xs
        new, m = learner_impl.update(k, ls, t, hyper)
        new = jax.tree.map(lambda a, b: jnp.where(ok, a, b), new, ls)
        return new, {**scalars(m), "_applied": ok.astype(jnp.float32)}

    def sweep_robots(ls, k):
        keys = jax.random.split(k, static.n_envs)
        return jax.lax.scan(one, ls, (keys, tr, valid))

    learner, m = scan_updates(sweep_robots, learner, key, static.updates_per_step)
    return learner, jax.tree.map(lambda x: x.reshape(-1), m)
