"""The trainer contract: every experiment is a chunked, pure, vmappable training program.

A *trainer* is bound to a hashable static config (shapes, names, iteration counts) and exposes
pure functions of a traced ``hyper`` pytree and a PRNG key:

    carry = trainer.init(key, hyper)                     # full training state
    carry, metrics = trainer.run_chunk(carry, hyper)     # iterations_per_chunk iterations
    ...  n_chunks times
    final = trainer.final_metrics(carry, hyper)          # scalar summary (optional)

``metrics`` is a dict of arrays whose leading axis is "evaluation points in this chunk" (the
same length every chunk), e.g. ``{"eval/score": [k], "iteration": [k], "train/td_error": [k]}``.
Because both functions are pure, ``launch.sweep`` can ``jax.vmap`` them over (hyper, seed),
shard that axis over devices, checkpoint ``carry`` between chunks and resume after a crash:
host I/O never enters traced code. ``run_trainer`` below is the plain single-run driver.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Protocol

import jax
import jax.numpy as jnp
import numpy as np

Array = jax.Array


class Trainer(Protocol):
    """What ``run_trainer`` and ``launch.sweep`` need from an experiment."""

    name: str
    n_chunks: int
    iterations_per_chunk: int

    def default_hyper(self) -> Any:
        """The traced hyper-parameters (a pytree of float/int leaves) at their defaults."""

    def init(self, key: Array, hyper: Any) -> Any:
        """Initial training carry (env states, learner state, buffers, counters)."""

    def run_chunk(self, carry: Any, hyper: Any) -> tuple[Any, dict[str, Array]]:
        """Advance ``iterations_per_chunk`` iterations; return metrics stacked on axis 0."""

    def learner_state(self, carry: Any) -> Any:
        """The part of ``carry`` worth keeping as a model checkpoint."""

    # optional: ``inert_hyper(hyper) -> {dotted key: reason}``, the hyper keys this program
    # never reads (the launcher refuses overrides of them; engine/inert.py)


def _key_name(k: Any) -> str:
    for attr in ("name", "key", "idx"):
        if hasattr(k, attr):
            return str(getattr(k, attr))
    return str(k)


def hyper_leaves(hyper: Any) -> dict[str, Any]:
    """Dotted key -> leaf of a hyper pytree (``{"learner.lr": 0.001, ...}``)."""
    flat, _ = jax.tree_util.tree_flatten_with_path(hyper)
    return {".".join(_key_name(k) for k in path): leaf for path, leaf in flat}


def as_arrays(tree: Any, on_host: bool = False) -> Any:
    """Turn every leaf of a hyper pytree into a float32/int32 array (needed before vmap).

    ``on_host=True`` gives numpy arrays: no device op per leaf, which on a GPU costs a
    dispatch and a sync each (thousands of them when a sweep stacks a batch of runs).
    """
    xp = np if on_host else jnp

    def conv(x):
        x = xp.asarray(x)
        if xp.issubdtype(x.dtype, xp.floating):
            return x.astype(xp.float32)
        if xp.issubdtype(x.dtype, xp.integer):
            return x.astype(xp.int32)
        return x

    return jax.tree.map(conv, tree)


def run_trainer(
    trainer: Trainer,
    hyper: Any | None = None,
    key: Array | None = None,
    on_chunk: Callable[[int, dict[str, np.ndarray]], None] | None = None,
) -> tuple[Any, dict[str, np.ndarray]]:
    """Run one training program chunk by chunk on the default device.

    Args:
        trainer: the experiment.
        hyper: traced hyper-parameters (defaults when None).
        key: PRNG key (``PRNGKey(0)`` when None).
        on_chunk: called after each chunk with its index and host-side metrics (progress,
            logging, checkpoints).

    Returns:
        ``(carry, metrics)`` where metrics are numpy arrays concatenated over chunks.
    """
    hyper = as_arrays(trainer.default_hyper() if hyper is None else hyper)
    key = jax.random.PRNGKey(0) if key is None else key
    init = jax.jit(trainer.init)
    chunk = jax.jit(trainer.run_chunk, donate_argnums=0)
    carry = init(key, hyper)
    out: list[dict[str, np.ndarray]] = []
    for i in range(trainer.n_chunks):
        carry, m = chunk(carry, hyper)
        m = jax.tree.map(np.asarray, m)
        out.append(m)
        if on_chunk is not None:
            on_chunk(i, m)
    metrics = {k: np.concatenate([o[k] for o in out], axis=0) for k in out[0]}
    return carry, metrics
