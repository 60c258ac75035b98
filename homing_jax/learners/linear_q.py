"""Linear Q layer: ``Q(s, a) = W[a] . phi(s) + b[a]``, learned online by TD(0) Q-learning
(``bias=False`` keeps ``b`` at 0: ``Q = W[a] . phi(s)``).

The paper writes the update as ``w <- w - eps_L * Delta`` with ``Delta`` the TD error; here it is
semi-gradient descent on ``0.5 * delta^2`` with the target held fixed, i.e.
``W[a] += eps_L * delta * phi(s)`` and ``b[a] += eps_L * delta``, where
``delta = r + gamma * (1 - terminated) * max_{a' allowed} Q(s', a') - Q(s, a)``.

Termination stops bootstrapping; truncation (time limit) does not change the target at all, so
it is not an argument here. Every choice of action -- greedy, exploratory, and the max of the
bootstrap -- goes through a boolean action mask so that actions not (yet) available can never be
picked or valued. Greedy ties go to the lowest index (deterministic, so evaluation is
reproducible).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

Array = jax.Array

GrowthMap = tuple[tuple[int, int], ...]


@struct.dataclass
class LinearQState:
    """Weights of the linear Q layer.

    Attributes:
        w: [num_actions, num_features] weights.
        b: [num_actions] biases.
    """

    w: Array
    b: Array


def linear_q_init(
    num_features: int, num_actions: int, dtype: jnp.dtype = jnp.float32
) -> LinearQState:
    """All-zero Q layer (Q = 0 everywhere: no action preferred before any reward)."""
    return LinearQState(
        w=jnp.zeros((num_actions, num_features), dtype), b=jnp.zeros((num_actions,), dtype)
    )


def q_values(state: LinearQState, phi: Array) -> Array:
    """Q-values [num_actions] of the features ``phi`` [num_features]."""
    return state.w @ phi.astype(state.w.dtype) + state.b


def masked_argmax(q: Array, mask: Array) -> Array:
    """Best allowed action (int32); ties go to the lowest index. ``mask`` must allow one."""
    return jnp.argmax(jnp.where(mask, q, -jnp.inf)).astype(jnp.int32)


def masked_max(q: Array, mask: Array) -> Array:
    """Largest allowed Q-value; 0 when nothing is allowed (keeps the target finite)."""
    best = jnp.max(jnp.where(mask, q, -jnp.inf))
    return jnp.where(jnp.any(mask), best, jnp.zeros_like(best))


def epsilon_greedy(key: Array, q: Array, mask: Array, epsilon: Array | float) -> Array:
    """With probability ``epsilon`` a uniform allowed action, else the greedy allowed one.

    Args:
        key: PRNG key.
        q: [num_actions] Q-values.
        mask: [num_actions] bool, allowed actions (at least one).
        epsilon: exploration probability (traced; 0 gives the greedy policy).

    Returns:
        int32 action index, always allowed by ``mask``.
    """
    coin_key, pick_key = jax.random.split(key)
    # -inf logits give masked actions probability exactly 0 (Gumbel-max never selects them).
    uniform_allowed = jax.random.categorical(pick_key, jnp.where(mask, 0.0, -jnp.inf))
    explore = jax.random.uniform(coin_key) < epsilon
    return jnp.where(explore, uniform_allowed, masked_argmax(q, mask)).astype(jnp.int32)


def td_target(
    q_next: Array, reward: Array, terminated: Array, next_mask: Array, gamma: Array | float
) -> Array:
    """``r + gamma * max_{a' in next_mask} Q(s', a')``, without the bootstrap on termination."""
    bootstrap = jnp.where(terminated, 0.0, masked_max(q_next, next_mask))
    return reward + gamma * bootstrap


def td_update(
    state: LinearQState,
    phi: Array,
    action: Array,
    reward: Array,
    next_phi: Array,
    terminated: Array,
    next_mask: Array,
    lr: Array | float,
    gamma: Array | float,
    bias: bool = True,
) -> tuple[LinearQState, Array]:
    """One TD(0) Q-learning step on the transition ``(phi, action, reward, next_phi)``.

    Args:
        state: current layer.
        phi: [F] features of s.
        action: int action taken in s.
        reward: scalar reward.
        next_phi: [F] features of s'.
        terminated: bool; True stops the bootstrap (truncation must NOT be passed here).
        next_mask: [A] bool, actions the max over Q(s', .) may use.
        lr: learning rate eps_L.
        gamma: discount.
        bias: learn the biases ``b`` (False: ``b`` keeps its value, 0 from
            :func:`linear_q_init`, and ``Q = W . phi``, the paper's ``w^T Phi(s)``).

    Returns:
        ``(new_state, delta)`` with ``delta`` the TD error before the step.
    """
    phi = phi.astype(state.w.dtype)
    target = jax.lax.stop_gradient(
        td_target(q_values(state, next_phi), reward, terminated, next_mask, gamma)
    )
    delta = target - q_values(state, phi)[action]
    # Gradient of 0.5 * delta^2 w.r.t. (W[a], b[a]) is -delta * (phi, 1); descend it.
    step = (lr * delta).astype(state.w.dtype)
    onehot = jax.nn.one_hot(action, state.w.shape[0], dtype=state.w.dtype)
    b = state.b + step * onehot if bias else state.b
    new = state.replace(w=state.w + step * onehot[:, None] * phi[None, :], b=b)
    return new, delta


def normalise_growth(new_to_source: Mapping[int, int] | Iterable[tuple[int, int]]) -> GrowthMap:
    """Turn ``{new: source}`` or ``((new, source), ...)`` into a sorted, validated tuple."""
    pairs = new_to_source.items() if isinstance(new_to_source, Mapping) else new_to_source
    out = tuple(sorted((int(n), int(s)) for n, s in pairs))
    news = [n for n, _ in out]
    if len(set(news)) != len(news):
        raise ValueError(f"an action is grown twice in {out}")
    if set(news) & {s for _, s in out}:
        raise ValueError(f"a grown action is also a source in {out}")
    return out


def grow_actions(
    state: LinearQState, new_to_source: Mapping[int, int] | Iterable[tuple[int, int]]
) -> LinearQState:
    """Initialise newly enabled actions from semantically close ones (paper, Section 3).

    Row ``new`` of ``w`` and ``b`` becomes a copy of row ``source``; every other row is left
    untouched, so the Q-values of the existing actions do not change.

    Args:
        state: the layer, already sized for the full action set.
        new_to_source: ``{new_index: source_index}`` or pairs; static (Python ints).

    Returns:
        The layer with the new rows filled in.
    """
    pairs = normalise_growth(new_to_source)
    if not pairs:
        return state
    new_idx = np.asarray([n for n, _ in pairs])
    src_idx = np.asarray([s for _, s in pairs])
    num_actions = state.w.shape[0]
    if max(new_idx.max(), src_idx.max()) >= num_actions or min(new_idx.min(), src_idx.min()) < 0:
        raise ValueError(f"growth {pairs} out of range for {num_actions} actions")
    return state.replace(
        w=state.w.at[new_idx].set(state.w[src_idx]), b=state.b.at[new_idx].set(state.b[src_idx])
    )
