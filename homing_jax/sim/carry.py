"""Loop flags batched from the start: fewer batching passes of a ``lax.scan`` body under ``vmap``.

Under ``jax.vmap``, ``lax.scan``'s batching rule looks for the carry's fixed point: it batches
the whole loop body, and whenever a carry leaf that entered unbatched leaves batched (a flag or
a counter the loop starts at a constant) it batches the body again with that leaf batched.
Nested loops multiply the passes. :func:`batched_like` ties such leaves to a batched value
before the loop, so they cost no extra pass. Values are unchanged: each leaf has an exact zero
subtracted (``x - 0`` keeps the sign of a float zero and every NaN), and XLA folds the tie away.

Tie the leaves a loop creates (flags, counters, sums), not a state that comes in: a leaf that
no step would make batched (a field of ``mjx.Data`` the physics never writes) would then be
computed per robot for nothing (``benchmarks/scan_batching.py`` measures both).
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp


def batched_like(tree: Any, ref: jax.Array) -> Any:
    """``tree`` with every numeric or boolean leaf tied to ``ref`` (same values).

    Args:
        tree: a loop carry (arrays; PRNG key leaves are passed through as they are).
        ref: an array that is batched wherever the loop runs batched (a commanded speed drawn
            with the robot's key, a PRNG key).

    Returns:
        The same pytree: where ``ref`` is batched under ``vmap``, every leaf is too.
    """
    if jax.dtypes.issubdtype(ref.dtype, jax.dtypes.prng_key):
        ref = jax.random.key_data(ref)
    r = jnp.ravel(ref)[0]
    zero = jnp.where(True, jnp.zeros((), r.dtype), r)  # exactly 0, yet batched like ref

    def tie(x):
        x = jnp.asarray(x)
        if jax.dtypes.issubdtype(x.dtype, jax.dtypes.prng_key):
            return x
        if x.dtype == jnp.bool_:
            return x | (zero != 0)
        return x - zero.astype(x.dtype)

    return jax.tree.map(tie, tree)
