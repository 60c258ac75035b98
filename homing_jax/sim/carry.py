"""Loop carries batched from the start: one batching pass of a ``lax.scan`` body under ``vmap``.

Under ``jax.vmap``, ``lax.scan``'s batching rule looks for the carry's fixed point: it batches
the whole loop body, and whenever a carry leaf that entered unbatched leaves batched (a counter,
a flag, a field of ``mjx.Data`` that does not depend on the robot yet) it batches the body again
with that leaf batched. Nested loops multiply the passes: a vmapped scan of homing steps batched
the MJX substep body 7 times (tracing a 7-move scan of 4 robots: 38 batching passes, 8 s on
2 cores). :func:`batched_like` makes every leaf of a carry depend on a batched value before the
loop, so the first pass is the fixed point. Values are unchanged: each leaf has an exact zero
subtracted (``x - 0`` keeps the sign of a float zero and every NaN), and outside ``vmap`` it
is an elementwise no-op on the loop's inputs.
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
