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

Perceptual growth (more retina stripes), two ways. Inside the compiled program (shapes are
static): the learner reads the full perception from the start, ``dim_growth`` names the
``(new, source)`` input dims (the trailing ones) that stay masked out of every DSOM distance
(``DSOMState.active``) until the update counter reaches the traced ``hyper.n_p``; then, exactly
once, each new dim's weights are cloned from its source and it becomes active
(:func:`maybe_grow_perception`). The map starts as the smaller map with the new dims already
cloned, so a run whose ``n_p`` is never reached computes what the smaller learner computes.
Without ``dim_growth`` there is no mask and nothing changes. Host side, between chunks:
``grow_perception`` appends cloned dims (``dsom.clone_input_dims``; the shape changes).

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

from homing_jax.contract import HyperNames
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
from homing_jax.learners.dsom_q_inert import NEVER_GROWS, unread_fields  # noqa: F401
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
        dim_growth: ``(new, source)`` input dims opened at ``n_p`` (perceptual growth; the new
            dims must be the last ones); empty (default): all dims active, no mask.
        q_bias: the Q layer learns a bias per action, ``Q = W[a] . phi + b[a]``; False: the
            paper's ``Q = w^T Phi(s)`` ("a linear combination of these basis functions"). With
            features that sum to 1 a bias adds no expressiveness, but its update moves the
            action's value in every state at once.
    """

    dsom: DSOMStatic = _PAPER_DSOM
    num_actions: int = 5
    initial_actions: tuple[int, ...] = (0, 1, 2)
    growth: GrowthMap | Mapping[int, int] = ((3, 0), (4, 1))
    dim_growth: GrowthMap | Mapping[int, int] = ()
    q_bias: bool = False

    def __post_init__(self) -> None:
        growth = normalise_growth(self.growth)
        object.__setattr__(self, "growth", growth)
        dims = tuple(sorted((int(n), int(s)) for n, s in dict(self.dim_growth).items()))
        object.__setattr__(self, "dim_growth", dims)
        base = self.dsom.dim - len(dims)
        if [n for n, _ in dims] != list(range(base, self.dsom.dim)) or (
            dims and not 0 <= min(s for _, s in dims) <= max(s for _, s in dims) < base
        ):
            raise ValueError(f"dim_growth {dims}: new dims must be the last, sources earlier")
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
        sigma: width of the DSOM activity (features of the Q layer). Not given by the paper:
            0.02, chosen on the facing study's sample sets 0-9 and confirmed on sets 12-21
            (docs/facing.md, "The Q layer's features"); the project's first value was 0.15.
        eps_l: Q learning rate before growth.
        eps_l_after: Q learning rate from the growth on (paper: 0.1 -> 0.01).
        gamma: discount.
        eps_pi: epsilon of the epsilon-greedy behaviour policy.
        n_b: update index at which the action set grows (float; inf = never).
        n_p: update index at which the perception grows (``DSOMQStatic.dim_growth``; unused
            without it).
    """

    eps_d: Array | float = 0.5
    eta: Array | float = 1.0
    sigma: Array | float = 0.02
    eps_l: Array | float = 0.1
    eps_l_after: Array | float = 0.01
    gamma: Array | float = 0.9
    eps_pi: Array | float = 0.25
    n_b: Array | float = 5000.0
    n_p: Array | float = 5000.0

    def dsom(self) -> DSOMHyper:
        """The map's part of the hyper-parameters."""
        return DSOMHyper(eps=self.eps_d, eta=self.eta, sigma=self.sigma)


@struct.dataclass
class DSOMQState:
    """Learner state: ``dsom`` map weights, ``q`` linear Q layer over the map's activity,
    ``step`` updates done (int32), ``mask`` [num_actions] allowed actions, ``grown`` whether the
    motor growth has happened."""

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


def maybe_grow_perception(
    static: DSOMQStatic, state: DSOMQState, hyper: DSOMQHyper
) -> tuple[DSOMQState, Array]:
    """Open the ``dim_growth`` input dims if ``step >= n_p`` and they are still masked.

    Each new dim's weights are set to its source's (the clone keeps every distance computed so
    far, since the new dim then repeats a stripe the map already knows) and its mask entry to 1;
    the running maximum and the Q layer are kept. ``jnp.where`` on the flag: shapes never change.

    Returns:
        ``(state, grew_now)``; ``grew_now`` is True for exactly one call per run.
    """
    dsom = state.dsom
    new, src = (np.asarray(c, np.int32) for c in zip(*static.dim_growth, strict=True))
    grow_now = (dsom.active[new[0]] <= 0) & (state.step.astype(jnp.float32) >= hyper.n_p)
    w = dsom.weights
    weights = jnp.where(grow_now, w.at[:, new].set(w[:, src]), w)
    active = jnp.where(grow_now, dsom.active.at[new].set(1.0), dsom.active)
    return state.replace(dsom=dsom.replace(weights=weights, active=active)), grow_now


def _init_map(key: Array, static: DSOMQStatic) -> DSOMState:
    """The map: uniform weights, or with ``dim_growth`` the smaller map's uniform weights plus
    the new dims as clones, masked out (so it equals the smaller map's init bit for bit)."""
    if not static.dim_growth:
        return dsom_init(key, static.dsom)
    base = static.dsom.dim - len(static.dim_growth)
    small = dsom_init(key, dataclasses.replace(static.dsom, dim=base))
    src = np.asarray([s for _, s in static.dim_growth], np.int32)
    active = jnp.asarray(np.arange(static.dsom.dim) < base, small.weights.dtype)
    weights = jnp.concatenate([small.weights, small.weights[:, src]], axis=1)
    return small.replace(weights=weights, active=active)


@dataclasses.dataclass(frozen=True)
class DSOMQ:
    """The DSOM-Q learner bound to its static config (fits ``base.Learner``; hashable)."""

    static: DSOMQStatic = DSOMQStatic()
    num_actions: int = dataclasses.field(init=False)
    # the learner contract (homing_jax/contract.py): no learning rate the trainer may set
    capabilities = frozenset({"action_mask", "q_values", "inert_hyper", "growth_points"})
    hyper_names = HyperNames(lr=None, gamma="gamma", epsilon="eps_pi")

    def inert_hyper(self, hyper: DSOMQHyper | None = None) -> dict[str, str]:
        """Fields this static config (and, for the growth step, ``hyper.n_b``) never reads."""
        return unread_fields(self.static.dim_growth, hyper)

    def __post_init__(self) -> None:
        object.__setattr__(self, "num_actions", self.static.num_actions)

    def growth_points(self, hyper: DSOMQHyper) -> dict[str, float]:
        """Update indices of the one-time growths: ``n_b`` (motor), ``n_p`` (perceptual, with
        ``dim_growth``); a value >= ``NEVER_GROWS`` is the explicit "never"."""
        out = {"n_b": float(np.asarray(hyper.n_b))}
        if self.static.dim_growth:
            out["n_p"] = float(np.asarray(hyper.n_p))
        return {k: v for k, v in out.items() if v < NEVER_GROWS}

    def init(self, key: Array, hyper: DSOMQHyper) -> DSOMQState:
        """Random map in [0, 1]^dim, zero Q layer, initial action mask (grown if ``n_b <= 0``)."""
        static = self.static
        state = DSOMQState(
            dsom=_init_map(key, static),
            q=linear_q_init(static.dsom.n_units, static.num_actions),
            step=jnp.zeros((), jnp.int32),
            mask=jnp.asarray(static.mask(False)),
            grown=jnp.zeros((), bool),
        )
        if static.dim_growth:  # n_p <= 0: the full perception from the start
            state = maybe_grow_perception(static, state, hyper)[0]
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
        if static.dim_growth:
            state, grew_p = maybe_grow_perception(static, state, hyper)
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
            bias=static.q_bias,
        )
        metrics = {
            "td_error": delta,
            "td_abs": jnp.abs(delta),
            "lr": jnp.asarray(lr, jnp.float32),
            "grew": grew,
            "num_allowed": jnp.sum(state.mask).astype(jnp.int32),
            "winner": winner,
        }
        if static.dim_growth:
            metrics["grew_perception"] = grew_p
            metrics["num_active_dims"] = jnp.sum(state.dsom.active).astype(jnp.int32)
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
            defaults), ``initial_actions`` and ``growth`` (the developmental schedule),
            ``dim_growth`` (perceptual growth at ``n_p``), ``q_bias`` (the Q layer's biases).

    Raises:
        ValueError: the observation is not 1-D.
    """
    if len(tuple(obs_spec.shape)) != 1:
        raise ValueError(f"dsom_q reads 1-D observations, got shape {tuple(obs_spec.shape)}")
    map_keys = ("n_units", "topology", "nb_link", "graph_seed", "shortcut_prob")
    dsom_kw = {k: static.pop(k) for k in map_keys if k in static}
    dsom = dataclasses.replace(_PAPER_DSOM, dim=int(obs_spec.shape[0]), **dsom_kw)
    return DSOMQ(DSOMQStatic(dsom=dsom, num_actions=int(num_actions), **static))
