"""The learner protocol shared by DSOM-Q, DQN and any user learner.

A learner is built for one task's observation and action count (``build(obs_spec,
num_actions, **static)``, registered with :func:`homing_jax.register_learner`) and is then a
set of pure functions over a state pytree and a traced ``hyper`` pytree:

* ``init(key, hyper) -> state``;
* ``act(key, state, obs, hyper, epsilon) -> action`` for a batch ``obs [n, *obs_shape]``:
  epsilon-greedy with ``epsilon [n]`` (0 is greedy), or the learner's own exploration rate
  when ``epsilon`` is None;
* ``update(key, state, data, hyper) -> (state, metrics)``: ``data`` is a minibatch
  (:class:`Transition` with a leading batch axis, sampled from a replay buffer) when
  ``update_mode == "replay"``, or one unbatched fresh transition when ``update_mode ==
  "online"`` (the trainer feeds the transitions of all robots in order).

Optional hooks the trainer uses when present: ``action_mask(state) -> [num_actions] bool``
(actions currently allowed, e.g. DSOM-Q's developmental growth: a fixed data set is then
sampled among transitions of allowed actions), ``load_params(state, data: bytes) -> state``
and ``params(state)`` (``init_from`` transfer and model files). Static configuration is bound
at build time; every float a sweep may vary lives in ``hyper``, so a vmap over hyper-parameters
needs one compile.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import jax

from homing_jax.types import NStepTransition, ObsSpec, Transition

Array = jax.Array
PRNGKey = jax.Array

UPDATE_MODES = ("replay", "online")


@runtime_checkable
class Learner(Protocol):
    """What the generic trainer needs from a learner (see the module docstring)."""

    num_actions: int
    update_mode: str

    def init(self, key: PRNGKey, hyper: Any) -> Any:
        """Return the initial learner state."""

    def default_hyper(self) -> Any:
        """The traced hyper-parameters at their defaults."""

    def act(
        self, key: PRNGKey, state: Any, obs: Array, hyper: Any, epsilon: Array | None = None
    ) -> Array:
        """Return int32 actions ``[n]`` for ``obs [n, *obs_shape]``."""

    def update(self, key: PRNGKey, state: Any, data: Any, hyper: Any) -> tuple[Any, dict]:
        """Return the new state and a dict of scalar metrics."""


__all__ = ["UPDATE_MODES", "Learner", "NStepTransition", "ObsSpec", "Transition"]
