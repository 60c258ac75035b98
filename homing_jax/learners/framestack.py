"""Acting frame stacks: the last ``k`` frames of every env stream, channels last.

The stack a learner acts on is padded at an episode start by repeating its first frame, exactly
as :func:`~homing_jax.learners.replay.replay_sample` rebuilds stacks from single frames, so the
replayed ``obs`` of a step equals the stack that was acted on.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

Array = jax.Array


def framestack_init(frame: Array, stack: int) -> Array:
    """``[..., *frame_shape] -> [..., *frame_shape, k]`` filled with ``frame`` (episode start)."""
    return jnp.repeat(frame[..., None], stack, axis=-1)


def framestack_push(stack: Array, frame: Array, is_start: Array) -> Array:
    """Append ``frame`` to an acting stack, refilling it where ``is_start`` (matches sampling).

    Args:
        stack: ``[n, *frame_shape, k]`` current stacks (oldest first).
        frame: ``[n, *frame_shape]`` newest frames.
        is_start: ``[n]`` bool, ``frame`` begins a new episode.
    """
    pushed = jnp.concatenate([stack[..., 1:], frame[..., None]], axis=-1)
    fresh = framestack_init(frame, stack.shape[-1])
    mask = jnp.reshape(is_start, is_start.shape + (1,) * (stack.ndim - is_start.ndim))
    return jnp.where(mask, fresh, pushed)
