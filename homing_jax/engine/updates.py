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
