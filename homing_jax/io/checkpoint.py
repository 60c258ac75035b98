"""Pytree checkpoints: msgpack (``flax.serialization``), never pickle, always atomic.

A checkpoint stores the leaves of a pytree by position together with their ``keystr`` paths
(for humans and for a structure check on load) and a free-form ``extra`` dict of plain values
and numpy arrays (chunk counters, metrics so far). Restoring needs a *template* of the same
structure, e.g. ``jax.eval_shape(init, ...)``: the pytree definition (dataclasses, optax
states) is code, not data, which is exactly why no pickle is needed.

Writes go to a temporary file in the same directory, are flushed and fsync'ed, then
``os.replace``'d over the target: a process killed at any instant (SIGKILL included) leaves
either the previous checkpoint or the new one, never a torn file.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import jax
import numpy as np
from flax import serialization

FORMAT_VERSION = 1


def _is_key_array(x: Any) -> bool:
    dtype = getattr(x, "dtype", None)
    return dtype is not None and jax.dtypes.issubdtype(dtype, jax.dtypes.prng_key)


def _to_host(x: Any) -> np.ndarray:
    # Typed PRNG keys have no numpy dtype: store their raw uint32 words instead.
    if _is_key_array(x):
        x = jax.random.key_data(x)
    return np.asarray(jax.device_get(x))


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (tmp file + fsync + ``os.replace``).

    Args:
        path: destination; its directory is created when missing.
        data: the bytes to write.

    Returns:
        The destination path.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    return path


def tree_to_bytes(tree: Any, extra: dict[str, Any] | None = None) -> bytes:
    """Serialise a pytree (plus ``extra``) to msgpack bytes."""
    leaves_with_paths, _ = jax.tree_util.tree_flatten_with_path(tree)
    payload = {
        "format": FORMAT_VERSION,
        "paths": [jax.tree_util.keystr(p) for p, _ in leaves_with_paths],
        "leaves": {str(i): _to_host(x) for i, (_, x) in enumerate(leaves_with_paths)},
        "extra": extra or {},
    }
    return serialization.msgpack_serialize(payload)


def tree_from_bytes(template: Any, data: bytes) -> tuple[Any, dict[str, Any]]:
    """Inverse of :func:`tree_to_bytes`.

    Args:
        template: a pytree of the stored structure (arrays or ``ShapeDtypeStruct`` leaves).
        data: bytes written by :func:`tree_to_bytes`.

    Returns:
        ``(tree, extra)`` with numpy leaves (typed PRNG keys re-wrapped as keys).

    Raises:
        ValueError: the stored structure differs from the template's.
    """
    payload = serialization.msgpack_restore(data)
    t_leaves, treedef = jax.tree_util.tree_flatten_with_path(template)
    paths = [jax.tree_util.keystr(p) for p, _ in t_leaves]
    if list(payload["paths"]) != paths:
        raise ValueError("checkpoint structure does not match the template (code changed?)")
    leaves = []
    for i, (_, t) in enumerate(t_leaves):
        x = np.asarray(payload["leaves"][str(i)])
        want = tuple(getattr(t, "shape", x.shape))
        if _is_key_array(t):
            # Default implementation: the trainers here create keys with jax.random.key.
            x = jax.random.wrap_key_data(x)
        elif x.shape != want:
            raise ValueError(f"checkpoint leaf {paths[i]} has shape {x.shape}, expected {want}")
        leaves.append(x)
    tree = jax.tree_util.tree_unflatten(treedef, leaves)
    return tree, dict(payload.get("extra", {}))


def save_tree(path: str | os.PathLike, tree: Any, extra: dict[str, Any] | None = None) -> Path:
    """Atomically write ``tree`` (and ``extra``) as a msgpack checkpoint at ``path``."""
    return atomic_write_bytes(path, tree_to_bytes(tree, extra))


def load_tree(path: str | os.PathLike, template: Any) -> tuple[Any, dict[str, Any]]:
    """Read a checkpoint written by :func:`save_tree`; see :func:`tree_from_bytes`."""
    return tree_from_bytes(template, Path(path).read_bytes())


def load_extra(path: str | os.PathLike) -> dict[str, Any]:
    """Only the ``extra`` dict of a checkpoint (no template needed)."""
    return dict(serialization.msgpack_restore(Path(path).read_bytes()).get("extra", {}))
