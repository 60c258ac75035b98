"""The learner protocol shared by DSOM-Q and DQN.

Both learners are pure: ``init`` builds a state pytree, ``act`` picks actions, ``update`` consumes
a transition (DSOM-Q, online) or a sampled batch (DQN) and returns the new state and a metrics
dict. Static configuration (shapes, network choice, buffer sizes) is bound when the learner object
is built; every float that a sweep may vary lives in the learner's ``Hyper`` pytree, which is an
explicit argument so that ``jax.vmap`` over hyper-parameters needs a single compile.
"""

from __future__ import annotations

from typing import Any, Protocol

import jax
from flax import struct

Array = jax.Array
PRNGKey = jax.Array


@struct.dataclass
class ObsSpec:
    """Shape and dtype of one (unbatched) observation."""

    shape: tuple[int, ...] = struct.field(pytree_node=False)
    dtype: Any = struct.field(pytree_node=False)


@struct.dataclass
class Transition:
    """One environment transition, unbatched (or with leading batch axes when stacked).

    ``terminated`` stops bootstrapping; ``truncated`` only ends the episode (the target still
    bootstraps from ``next_obs``). ``action_mask`` lists the actions allowed at ``next_obs``.
    """

    obs: Array
    action: Array
    reward: Array
    next_obs: Array
    terminated: Array
    truncated: Array


@struct.dataclass
class NStepTransition(Transition):
    """An n-step transition (``replay_sample`` with ``n_step > 1``).

    ``reward`` is the discounted sum of the window's rewards and ``discount`` (``gamma**m`` for
    a window of ``m`` steps) replaces ``gamma`` in the bootstrap; ``terminated``/``truncated``
    are those of the window's last step.
    """

    discount: Array


class Learner(Protocol):
    """What the training loop needs from a learner."""

    num_actions: int

    def init(self, key: PRNGKey, hyper: Any) -> Any:
        """Return the initial learner state."""

    def act(self, key: PRNGKey, state: Any, obs: Array, hyper: Any, explore: bool) -> Array:
        """Return an int32 action for ``obs`` (epsilon-greedy when ``explore``)."""

    def update(self, key: PRNGKey, state: Any, data: Any, hyper: Any) -> tuple[Any, dict]:
        """Return the new state and a dict of scalar metrics."""
