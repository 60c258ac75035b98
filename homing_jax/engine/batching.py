"""Host-side inputs of a batch of runs: stacked hyper-parameters and per-seed PRNG keys."""

from __future__ import annotations

import functools

import jax
import numpy as np

from homing_jax.engine.loop import as_arrays


@functools.cache
def fold_in_many():
    """``vmap(fold_in)`` over data, jitted once."""
    return jax.jit(jax.vmap(jax.random.fold_in, (None, 0)))


def stack_inputs(group, runs, seed: int) -> tuple[np.ndarray, object]:
    """``(keys, hyper)`` stacked over ``runs`` (``(config_id, seed_index)`` pairs) of a group.

    Seed i gets ``fold_in(key(seed), i)`` in every config (common random numbers across
    configs, distinct keys across seeds).
    """
    pos = {c: i for i, c in enumerate(group.config_ids)}
    configs = {c for c, _ in runs}
    per_config = {c: as_arrays(group.hypers[pos[c]], on_host=True) for c in configs}
    hyper = jax.tree.map(lambda *xs: np.stack(xs), *[per_config[c] for c, _ in runs])
    seeds = np.asarray([s for _, s in runs], np.uint32)
    keys = np.asarray(fold_in_many()(jax.random.PRNGKey(seed), seeds))
    return keys, hyper
