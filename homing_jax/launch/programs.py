"""The compiled programs of a sweep's static group: ``init`` and ``run_chunk`` over the runs.

Every output leaf carries the (config x seed) axis first, sharded over a 1-D mesh of devices;
the runs of a batch are computed side by side (``vmap``) or, with the spec's ``vmap_width``,
that many at a time (see :func:`_lanes`). Programs are cached per (trainer, sharding, width),
so repeated sweeps (notebooks, resume, tests) do not recompile or retrace.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
from jax.sharding import NamedSharding, PartitionSpec

from homing_jax.engine.loop import Trainer, as_arrays
from homing_jax.launch.sweep_plan import _cached

_PROGRAMS: dict[tuple[Any, ...], tuple[Trainer, Any, Any]] = {}


def _auto_batch(trainer: Trainer, hyper: Any, n_devices: int) -> int | None:
    # Size batches from the carry's bytes and the device's memory limit (GPUs report one; CPU
    # does not, hence no limit). Factor 4: carry, donated copy, metrics and temporaries.
    stats = jax.local_devices()[0].memory_stats() or {}
    limit = stats.get("bytes_limit")
    if not limit:
        return None
    shape = jax.eval_shape(trainer.init, jax.random.PRNGKey(0), as_arrays(hyper))
    per_run = sum(x.size * x.dtype.itemsize for x in jax.tree.leaves(shape))
    return max(1, int(0.8 * limit * n_devices / (4 * max(per_run, 1))))


def _lanes(fn, sharding: NamedSharding, width: int | None):
    """``fn`` over the leading (config x seed) axis of every argument: one ``vmap`` of all lanes,
    or with ``width`` each device's lanes ``width`` at a time (``lax.map``), e.g. 1 on a CPU,
    where a vmap over runs turns each run's convolutions into one grouped convolution that
    XLA's CPU backend runs about 2x slower than the same convolutions one after another."""
    if width is None:
        return jax.vmap(fn)

    def local(*args):
        n = jax.tree.leaves(args)[0].shape[0]  # this device's lanes
        w = min(width, n)
        k, r = divmod(n, w)

        def fold(x):  # explicit shapes: leaves may have zero-size axes
            return x[: k * w].reshape((k, w, *x.shape[1:]))

        out = jax.lax.map(lambda a: jax.vmap(fn)(*a), jax.tree.map(fold, args))
        out = jax.tree.map(lambda x: x.reshape((k * w, *x.shape[2:])), out)
        if r:  # the lanes past the last whole group of ``w``, side by side
            rest = jax.vmap(fn)(*jax.tree.map(lambda x: x[k * w :], args))
            out = jax.tree.map(lambda a, b: jnp.concatenate([a, b]), out, rest)
        return out

    spec = PartitionSpec("runs")
    return jax.shard_map(local, mesh=sharding.mesh, in_specs=spec, out_specs=spec, check_vma=False)


def _programs(trainer: Trainer, sharding: NamedSharding, width: int | None = None):
    # Every output leaf carries the (config x seed) axis first: one sharding covers them all.
    def make():
        init = jax.jit(_lanes(trainer.init, sharding, width), out_shardings=sharding)
        chunk = jax.jit(
            _lanes(trainer.run_chunk, sharding, width), donate_argnums=0, out_shardings=sharding
        )
        return trainer, init, chunk  # the trainer is kept alive so that its id stays unique

    _, init, chunk = _cached(_PROGRAMS, (id(trainer), sharding, width), make)
    return init, chunk
