"""Multi-host plumbing of the sweep launcher: host data to sharded arrays and back, barriers,
agreement checks, and the error raised when another process dies.

With one process every function is the plain ``jax.device_put`` / ``jax.device_get``; under
``jax.distributed`` the arrays are built from host copies on every process, gathered with one
compiled all-gather per tree (in pieces), and a failed collective becomes a
:class:`~homing_jax.errors.ProcessLostError` that says how to resume.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from typing import Any

import jax
import numpy as np
from jax.sharding import NamedSharding, PartitionSpec

from homing_jax.errors import ProcessLostError


def _put(tree: Any, sharding: NamedSharding) -> Any:
    if jax.process_count() == 1:
        return jax.device_put(tree, sharding)

    # Every process holds the whole (identically built) batch and gives its devices their rows.
    def put(x):
        x = np.asarray(x)
        return jax.make_array_from_callback(x.shape, sharding, lambda idx: x[idx])

    return jax.tree.map(put, tree)


def _get(tree: Any) -> Any:
    if jax.process_count() == 1:
        return jax.device_get(tree)
    try:
        return _allgather(tree)
    except jax.errors.JaxRuntimeError as e:
        raise _lost(e) from e


# Bytes of one gather program's output: each device holds a replicated copy of what it gathers
# (all runs of the batch), so a big carry (a DQN learner: ~27 MB per run) goes in pieces.
_GATHER_BYTES = 256 * 2**20


def _allgather(tree: Any) -> Any:
    # Few programs per tree (multihost_utils.process_allgather compiles one per leaf: dozens of
    # compiles on the first chunk and checkpoint), each leaf then read from a local copy.
    leaves, treedef = jax.tree.flatten(tree)
    shardings = {x.sharding if isinstance(x, jax.Array) else None for x in leaves}
    if len(shardings) != 1 or not isinstance(next(iter(shardings)), NamedSharding):
        from jax.experimental import multihost_utils

        return multihost_utils.process_allgather(tree, tiled=True)
    gather = _gather_program(NamedSharding(next(iter(shardings)).mesh, PartitionSpec()))
    out, piece, size = [], [], 0
    for x in [*leaves, None]:  # None: flush the last piece
        if piece and (x is None or size + x.nbytes > _GATHER_BYTES):
            out += [np.asarray(y.addressable_data(0)) for y in gather(piece)]
            piece, size = [], 0
        if x is not None:
            piece.append(x)
            size += x.nbytes
    return treedef.unflatten(out)


@functools.cache
def _gather_program(replicated: NamedSharding):
    return jax.jit(lambda xs: xs, out_shardings=replicated)


def _lost(e: Exception) -> ProcessLostError:
    first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
    return ProcessLostError(
        f"process {jax.process_index()} of {jax.process_count()}: a collective with the other "
        f"processes failed ({first}); another process has probably died. Every committed "
        "chunk is saved: start the same command with --resume on every host"
    )


def _sync(name: str) -> None:
    """Barrier across the processes of a multi-host sweep (nothing on one process)."""
    if jax.process_count() == 1:
        return
    from jax.experimental import multihost_utils

    try:
        multihost_utils.sync_global_devices(f"homing_jax.sweep.{name}")
    except jax.errors.JaxRuntimeError as e:
        raise _lost(e) from e


def _same_everywhere(what: str, values: Sequence[int], hint: str) -> None:
    """Raise unless every process of a multi-host sweep holds the same ``values``."""
    if jax.process_count() == 1:
        return
    from jax.experimental import multihost_utils

    try:
        rows = np.asarray(multihost_utils.process_allgather(np.asarray(values, np.int64)))
    except jax.errors.JaxRuntimeError as e:
        raise _lost(e) from e
    rows = rows.reshape(jax.process_count(), -1)
    if (rows != rows[0]).any():
        per = "; ".join(f"process {i}: {r.tolist()}" for i, r in enumerate(rows))
        raise RuntimeError(f"{what} differ between processes ({per}); {hint}")
