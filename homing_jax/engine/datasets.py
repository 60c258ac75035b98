"""Fixed transition sets of the generic trainer's ``data="dataset"`` regime."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from homing_jax.types import Transition

Array = jax.Array


@struct.dataclass
class Dataset:
    """Fixed transition sets, each sorted by action, drawn from in O(num_actions) per sample."""

    data: Transition  # [S, N, ...], each set sorted by action
    counts: Array  # [S, A] int32
    offsets: Array  # [S, A] int32

    def draw(self, key: Array, n: int, allowed: Array | None, index: Array) -> Transition:
        """``n`` transitions of set ``index`` drawn uniformly among those whose action is
        ``allowed``."""
        counts, offsets = self.counts[index], self.offsets[index]
        c = counts if allowed is None else jnp.where(allowed, counts, 0)
        cum = jnp.cumsum(c)
        u = jax.random.randint(key, (n,), 0, jnp.maximum(cum[-1], 1))
        a = jnp.searchsorted(cum, u, side="right")
        idx = offsets[a] + u - (cum[a] - c[a])
        return jax.tree.map(lambda x: x[index][idx], self.data)


def sorted_dataset(data: Transition | list[Transition], num_actions: int) -> Dataset:
    sets = data if isinstance(data, list | tuple) else [data]
    sorted_sets, counts, offsets = [], [], []
    for d in sets:
        actions = np.asarray(d.action).astype(np.int64)
        if actions.ndim != 1 or actions.size == 0:
            raise ValueError("a data set needs a leading axis of at least one transition")
        if actions.size != np.asarray(sets[0].action).size:
            raise ValueError("data sets must all hold the same number of transitions")
        if actions.min() < 0 or actions.max() >= num_actions:
            raise ValueError(f"data set actions must lie in [0, {num_actions})")
        order = np.argsort(actions, kind="stable")
        c = np.bincount(actions, minlength=num_actions).astype(np.int32)
        counts.append(c)
        offsets.append(np.concatenate([[0], np.cumsum(c)[:-1]]).astype(np.int32))
        sorted_sets.append(jax.tree.map(lambda x, o=order: np.asarray(x)[o], d))
    stacked = jax.tree.map(lambda *xs: jnp.asarray(np.stack(xs)), *sorted_sets)
    return Dataset(stacked, jnp.asarray(np.stack(counts)), jnp.asarray(np.stack(offsets)))
