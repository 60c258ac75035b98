"""DSOM-Q: developmental neuro-Q-learning (Dutech et al., "Self-organizing developmental RL").

Perceptions ``s`` feed a DSOM; its normalised activity ``phi(s)`` feeds a linear Q layer with one
output per action (see ``dsom.py`` and ``linear_q.py``). Learning is online, one transition per
``update``:

1. developmental growth, if due (below);
2. the DSOM adapts on ``obs`` (unsupervised, elastic step);
3. TD(0) Q-learning on ``(phi(obs), a, r, phi(next_obs))``, both features taken from the map
   *after* step 2, so the layer learns on the representation it is next evaluated with.

Motor growth. The learner starts with ``initial_actions`` allowed (e.g. the paper's 3 crude
actions). When the update counter reaches ``hyper.n_b`` the mask opens to the full set, each
new action's weights are copied from its "semantically close" source (``growth`` pairs, e.g.
turn-right-slowly <- turn-right), and the Q learning rate switches from ``eps_l`` to
``eps_l_after``. This happens exactly once, through ``jnp.where`` on a ``grown`` flag, so
``n_b`` is a traced float: a sweep can vmap over it, and ``n_b = inf`` never grows (the 3-action
scenario) while ``n_b <= 0`` grows at ``init`` (the direct scenario). Counters are int32 compared
as float32, exact up to 2**24 updates.

Perceptual growth (more retina stripes) changes the input shape, so it is a host-side step
between compiled chunks: ``grow_perception`` clones old input dimensions into new ones, leaving
every unit's old coordinates unchanged (``dsom.clone_input_dims``).

The default action order follows the paper's listing: 0 turn-right, 1 turn-left, 2 stop,
3 turn-right-slowly, 4 turn-left-slowly; a task with another order must pass its own mapping.
The mask is the learner's own developmental mask: it is used for acting and for the bootstrap
max; transitions are expected to use allowed actions (as the paper samples them).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Mapping
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from homing_jax.learners.base import Transition
from homing_jax.learners.dsom import (
    DSOMHyper,
    DSOMState,
    DSOMStatic,
    clone_input_dims,
    dsom_activity,
    dsom_init,
    dsom_update,
)
from homing_jax.learners.linear_q import (
    GrowthMap,
    LinearQState,
    epsilon_greedy,
    grow_actions,
    linear_q_init,
    masked_argmax,
    normalise_growth,
    q_values,
    td_update,
)

Array = jax.Array

_PAPER_DSOM = DSOMStatic(n_units=64, dim=3, topology="small_world", nb_link=1)


@dataclasses.dataclass(frozen=True)
class DSOMQStatic:
    """Shapes and the developmental action schedule (closed over; changing it recompiles).

    Attributes:
        dsom: map configuration (paper: 64 units, small world, nb_link 1, 3 stripes).
        num_actions: size of the full action set (Q outputs exist for all from the start).
        initial_actions: actions allowed before growth.
        growth: ``(new, source)`` pairs enabled at ``n_b``; a dict is accepted and normalised.
    """

    dsom: DSOMStatic = _PAPER_DSOM
    num_actions: int = 5
    initial_actions: tuple[int, ...] = (0, 1, 2)
    growth: GrowthMap | Mapping[int, int] = ((3, 0), (4, 1))

    def __post_init__(self) -> None:
        growth = normalise_growth(self.growth)
        object.__setattr__(self, "growth", growth)
        object.__setattr__(self, "initial_actions", tuple(int(a) for a in self.initial_actions))
        initial = set(self.initial_actions)
        new = {n for n, _ in growth}
        everything = initial | new
        if not initial or min(everything) < 0 or max(everything) >= self.num_actions:
            raise ValueError(f"actions {sorted(everything)} invalid for {self.num_actions}")
        if new & initial:
            raise ValueError(f"grown actions {sorted(new & initial)} are already allowed")
        if not {s for _, s in growth} <= initial:
            raise ValueError(f"growth sources {growth} must be initial actions")

    def mask(self, grown: bool) -> np.ndarray:
        """Bool action mask [num_actions] before (``grown=False``) or after growth."""
        allowed = set(self.initial_actions)
        if grown:
            allowed |= {n for n, _ in self.growth}
        return np.isin(np.arange(self.num_actions), sorted(allowed))


@struct.dataclass
class DSOMQHyper:
    """Traced DSOM-Q hyper-parameters (paper values as defaults; vmappable).

    Attributes:
        eps_d: DSOM learning rate.
        eta: DSOM elasticity.
        sigma: width of the DSOM activity (features of the Q layer).
        eps_l: Q learning rate before growth.
        eps_l_after: Q learning rate from the growth on (paper: 0.1 -> 0.01).
        gamma: discount.
        eps_pi: epsilon of the epsilon-greedy behaviour policy.
        n_b: update index at which the action set grows (float; inf = never).
    """

    eps_d: Array | float = 0.5
    eta: Array | float = 1.0
    sigma: Array | float = 0.15
    eps_l: Array | float = 0.1
    eps_l_after: Array | float = 0.01
    gamma: Array | float = 0.9
    eps_pi: Array | float = 0.25
    n_b: Array | float = 5000.0

    def dsom(self) -> DSOMHyper:
        """The map's part of the hyper-parameters."""
        return DSOMHyper(eps=self.eps_d, eta=self.eta, sigma=self.sigma)


@struct.dataclass
class DSOMQState:
    """Learner state.

    Attributes:
        dsom: map weights.
        q: linear Q layer over the map's activity.
        step: number of updates done (int32).
        mask: [num_actions] bool, currently allowed actions.
        grown: whether the motor growth has happened.
    """

    dsom: DSOMState
    q: LinearQState
    step: Array
    mask: Array
    grown: Array


def maybe_grow(
    static: DSOMQStatic, state: DSOMQState, hyper: DSOMQHyper
) -> tuple[DSOMQState, Array]:
    """Apply the motor growth if ``step >= n_b`` and it has not happened yet.

    Returns:
        ``(state, grew_now)``; ``grew_now`` is True for exactly one call per run.
    """
    grow_now = jnp.logical_and(
        jnp.logical_not(state.grown), state.step.astype(jnp.float32) >= hyper.n_b
    )
    grown_q = grow_actions(state.q, static.growth)
    q = jax.tree.map(lambda g, old: jnp.where(grow_now, g, old), grown_q, state.q)
    mask = jnp.where(grow_now, jnp.asarray(static.mask(True)), state.mask)
    return state.replace(q=q, mask=mask, grown=jnp.logical_or(state.grown, grow_now)), grow_now


@dataclasses.dataclass(frozen=True)
class DSOMQ:
    """The DSOM-Q learner bound to its static config (fits ``base.Learner``; hashable)."""

    static: DSOMQStatic = DSOMQStatic()
    num_actions: int = dataclasses.field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "num_actions", self.static.num_actions)

    def init(self, key: Array, hyper: DSOMQHyper) -> DSOMQState:
        """Random map in [0, 1]^dim, zero Q layer, initial action mask (grown if ``n_b <= 0``)."""
        static = self.static
        state = DSOMQState(
            dsom=dsom_init(key, static.dsom),
            q=linear_q_init(static.dsom.n_units, static.num_actions),
            step=jnp.zeros((), jnp.int32),
            mask=jnp.asarray(static.mask(False)),
            grown=jnp.zeros((), bool),
        )
        return maybe_grow(static, state, hyper)[0]

    def features(self, state: DSOMQState, obs: Array, hyper: DSOMQHyper) -> Array:
        """DSOM activity phi(obs) [n_units]."""
        return dsom_activity(self.static.dsom, state.dsom, obs, hyper.dsom())

    def q_values(self, state: DSOMQState, obs: Array, hyper: DSOMQHyper) -> Array:
        """Q(obs, .) [num_actions] (masked actions included; see ``state.mask``)."""
        return q_values(state.q, self.features(state, obs, hyper))

    def act_one(
        self, key: Array, state: DSOMQState, obs: Array, hyper: DSOMQHyper, epsilon: Array
    ) -> Array:
        """Epsilon-greedy allowed action for one ``obs`` (int32; ``epsilon`` 0 is greedy)."""
        q = self.q_values(state, obs, hyper)
        return epsilon_greedy(key, q, state.mask, epsilon)

    def act(
        self,
        key: Array,
        state: DSOMQState,
        obs: Array,
        hyper: DSOMQHyper,
        epsilon: Array | None = None,
    ) -> Array:
        """Epsilon-greedy allowed actions ``[n]`` for ``obs [n, dim]`` (learner protocol).

        ``epsilon`` (scalar or ``[n]``) defaults to the paper's behaviour policy ``eps_pi``.
        """
        n = obs.shape[0]
        eps = hyper.eps_pi if epsilon is None else epsilon
        eps = jnp.broadcast_to(jnp.asarray(eps, jnp.float32), (n,))
        keys = jax.random.split(key, n)
        return jax.vmap(self.act_one, (0, None, 0, None, 0))(keys, state, obs, hyper, eps)

    update_mode = "online"  # one update per fresh transition, in order

    def default_hyper(self) -> DSOMQHyper:
        """The paper's values (developmental: 0.1 -> 0.01 at N_B = 5000)."""
        return DSOMQHyper()

    def action_mask(self, state: DSOMQState) -> Array:
        """Actions currently allowed (the developmental motor growth adds some)."""
        return state.mask

    def greedy(self, state: DSOMQState, obs: Array, hyper: DSOMQHyper) -> Array:
        """Greedy allowed action for ``obs`` (no key needed)."""
        return masked_argmax(self.q_values(state, obs, hyper), state.mask)

    def update(
        self, key: Array, state: DSOMQState, transition: Transition, hyper: DSOMQHyper
    ) -> tuple[DSOMQState, dict[str, Array]]:
        """One online iteration: growth if due, DSOM step on obs, TD(0) step on the Q layer.

        Args:
            key: unused (the update is deterministic); kept for the Learner protocol.
            state: learner state.
            transition: one unbatched transition; only ``terminated`` stops the bootstrap.
            hyper: hyper-parameters.

        Returns:
            ``(new_state, metrics)`` with scalar ``td_error``, ``lr``, ``grew``,
            ``num_allowed`` and ``winner``.
        """
        del key
        static = self.static
        state, grew = maybe_grow(static, state, hyper)
        dsom_state, winner = dsom_update(static.dsom, state.dsom, transition.obs, hyper.dsom())
        state = state.replace(dsom=dsom_state)
        phi = self.features(state, transition.obs, hyper)
        next_phi = self.features(state, transition.next_obs, hyper)
        lr = jnp.where(state.grown, hyper.eps_l_after, hyper.eps_l)
        q, delta = td_update(
            state.q,
            phi,
            transition.action,
            transition.reward,
            next_phi,
            transition.terminated,
            state.mask,
            lr,
            hyper.gamma,
        )
        metrics = {
            "td_error": delta,
            "td_abs": jnp.abs(delta),
            "lr": jnp.asarray(lr, jnp.float32),
            "grew": grew,
            "num_allowed": jnp.sum(state.mask).astype(jnp.int32),
            "winner": winner,
        }
        return state.replace(q=q, step=state.step + 1), metrics

    def grow_perception(
        self, state: DSOMQState, sources: Iterable[int]
    ) -> tuple[DSOMQ, DSOMQState]:
        """Add input dimensions cloned from ``sources`` (host-side: the input shape changes).

        Old map coordinates and the whole Q layer are kept, so what was learned on the smaller
        perception carries over; feed the new learner observations of ``dim + len(sources)``.

        Returns:
            ``(new_learner, new_state)``; the learner's static config has the larger ``dim``.
        """
        new_dsom_static, dsom_state = clone_input_dims(
            self.static.dsom, state.dsom, tuple(int(s) for s in sources)
        )
        learner = DSOMQ(dataclasses.replace(self.static, dsom=new_dsom_static))
        return learner, state.replace(dsom=dsom_state)


def build_dsom_q(obs_spec: Any, num_actions: int, **static: Any) -> DSOMQ:
    """The ``"dsom_q"`` learner for a flat observation of ``dim`` features.

    Args:
        obs_spec: a 1-D float observation (the retina: one value per stripe).
        num_actions: size of the task's full action set.
        **static: ``n_units``, ``topology``, ``nb_link``, ``graph_seed`` (the map; paper
            defaults), ``initial_actions`` and ``growth`` (the developmental schedule).

    Raises:
        ValueError: the observation is not 1-D.
    """
    if len(tuple(obs_spec.shape)) != 1:
        raise ValueError(f"dsom_q reads 1-D observations, got shape {tuple(obs_spec.shape)}")
    map_keys = ("n_units", "topology", "nb_link", "graph_seed", "shortcut_prob")
    dsom_kw = {k: static.pop(k) for k in map_keys if k in static}
    dsom = dataclasses.replace(_PAPER_DSOM, dim=int(obs_spec.shape[0]), **dsom_kw)
    return DSOMQ(DSOMQStatic(dsom=dsom, num_actions=int(num_actions), **static))
