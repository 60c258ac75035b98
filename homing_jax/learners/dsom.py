"""Dynamic Self-Organizing Map (DSOM, Rougier & Boniface 2011), pure JAX.

The learning rule is the one of Rougier & Boniface's reference implementation ("Dynamic
self-organising map", Neurocomputing 74(11), 2011). One online step for an input ``x`` (shape
``[dim]``), unit weights ``w`` (shape ``[n, dim]``) and the running maximum ``M`` kept in the
state::

    D_i    = ||x - w_i||^2                       squared input distances
    M      = max(M, max_i D_i)                   running maximum over the whole run (starts at 0)
    d_i    = sqrt(D_i / M)                       normalised input distances, in [0, 1]
    s      = argmin_i D_i
    h_i    = exp(-g(p_i, p_s)^2 / (eta * d_s)^2)                      (h = 0 when d_s == 0)
    w_i   += eps * d_i * h_i * (x - w_i)

Unlike the Kohonen SOM there is no decaying schedule: the update is proportional to how far each
unit is from the input, so the map keeps tracking a changing input distribution (life-long
learning, which is what the developmental learner needs when its perception grows). Since
``d_i <= 1`` and ``h_i <= 1``, a unit never moves past the input for ``eps <= 1``, whatever the
scale of the inputs. ``M`` only grows; it is updated *before* ``d`` is computed, so the farthest
unit of the very first input has ``d = 1``. When every unit coincides with the input (``M == 0``)
nothing moves.

``g(p_i, p_s)`` is the distance between unit positions, normalised so that the map's largest
distance (the diagonal of a grid, the diameter of a graph) is 1; see the topologies below.

Input mask (``DSOMState.active``, perceptual growth inside a compiled program, where shapes are
fixed): a [dim] 0/1 vector; every squared distance (``D``, hence ``M``, ``d``, the winner, the
neighbourhood width and the activity) sums over the active dims only, and inactive weights do not
move (``dsom_q.maybe_grow_perception`` opens dims, cloning their weights). ``None`` (the
default) is the plain rule above, with not one operation added.

Topologies (``DSOMStatic.topology``), built once in numpy and embedded as constants:

* ``"grid1d"``: a chain, ``p_i = i / (n - 1)``.
* ``"grid2d"``: the most square ``rows x cols`` factorisation of ``n`` (``rows <= cols``). As in
  the reference, each grid axis is scaled to [0, 1] (row ``r`` at ``r / (rows - 1)``, column ``c``
  at ``c / (cols - 1)``) and Euclidean distances are divided by ``sqrt(number of axes)``, so the
  diagonal is 1. A one-row grid (prime ``n``) has a single axis and is the chain; the reference
  would still divide by ``sqrt(2)`` there. Adjacency is the 4-neighbourhood.
* ``"small_world"``: a Newman-Watts small world. Start from a ring lattice where every unit is
  linked to its ``k = ceil(nb_link / 2)`` nearest units on each side (degree ``2k >= nb_link``,
  connected), then *add* ``round(shortcut_prob * n * k)`` random shortcuts between unlinked pairs,
  drawn with ``numpy.random.default_rng(graph_seed)``. Shortcuts are only added, never rewired,
  so the degree bound and connectedness are guaranteed for every seed. Distances are all-pairs
  shortest-path hop counts (BFS) divided by the diameter.

Activity (``dsom_activity``): a normalised Gaussian of the input distance,
``phi_i = exp(-||x - w_i||^2 / (2 sigma^2)) / sum_j exp(-||x - w_j||^2 / (2 sigma^2))``. It is the
feature vector of the linear Q layer. The normalisation (a partition of unity) keeps
``||phi||_2 <= ||phi||_1 = 1`` whatever the map or the input, so a TD step with rate ``eps_L`` never
moves Q(s, a) by more than ``eps_L * |delta|`` (stable for ``eps_L < 1``), and an input far from
every unit (e.g. right after perceptual growth) still has features instead of all-zero ones.
``sigma`` sets the smoothness: small sigma gives the winner's one-hot (state aggregation), a
larger one interpolates between neighbouring prototypes. It is computed as a softmax, so it
never underflows to 0/0.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from homing_jax.learners.dsom_topology import (  # noqa: F401  (re-exported)
    DSOMStatic,
    Topology,
    hop_distances,
    small_world_adjacency,
    topology,
)

Array = jax.Array


@struct.dataclass
class DSOMHyper:
    """Traced DSOM parameters (vmappable).

    Attributes:
        eps: learning rate of the elastic update (paper's eps_D = 0.5; the reference's figures
            use 0.1). In [0, 1].
        eta: elasticity (paper: 1.0; the reference's figures use 1.75 to 2); larger is stiffer.
            Must be > 0.
        sigma: width of the Gaussian activity (input-space units). Must be > 0. Default
            0.02, as DSOM-Q's (``dsom_q.DSOMQHyper``).
    """

    eps: Array | float = 0.5
    eta: Array | float = 1.0
    sigma: Array | float = 0.02


@struct.dataclass
class DSOMState:
    """Learned DSOM state.

    Attributes:
        weights: [n_units, dim] unit weights.
        dist_max: scalar, running maximum ``M`` of the squared input distances seen so far (0
            before the first input); it normalises the input distances of every step.
        active: [dim] 0/1 input mask (float), or ``None`` for all dims (see module docstring).
    """

    weights: Array
    dist_max: Array
    active: Array | None = None


def dsom_init(key: Array, static: DSOMStatic, dtype: jnp.dtype = jnp.float32) -> DSOMState:
    """Uniform random weights in [0, 1]^dim and no input seen yet (``dist_max = 0``).

    Args:
        key: PRNG key.
        static: map configuration.
        dtype: weight dtype.

    Returns:
        The initial ``DSOMState``.
    """
    weights = jax.random.uniform(key, (static.n_units, static.dim), dtype)
    return DSOMState(weights=weights, dist_max=jnp.zeros((), dtype))


def _safe_sqrt(sq: Array) -> Array:
    """Square root whose value *and gradient* are finite at 0."""
    pos = sq > 0
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, sq, 1.0)), 0.0)


def _masked(state: DSOMState, diff: Array) -> Array:
    """``diff`` [..., dim] with the inactive dims zeroed (as is when the mask is ``None``).

    The difference is masked, not its square: with every dim active the sums then compile to
    the plain rule's bit for bit (masking ``diff * diff`` lets XLA fuse the sum differently)."""
    return diff if state.active is None else diff * state.active


def _sq_dist(state: DSOMState, diff: Array) -> Array:
    """Squared distances over the active dims of ``diff`` [..., dim]."""
    return jnp.sum(_masked(state, diff) ** 2, axis=-1)


def dsom_winner(state: DSOMState, x: Array) -> Array:
    """Index (int32) of the unit closest to ``x`` (over the active dims)."""
    return jnp.argmin(_sq_dist(state, state.weights - x)).astype(jnp.int32)


def dsom_update(
    static: DSOMStatic, state: DSOMState, x: Array, hyper: DSOMHyper
) -> tuple[DSOMState, Array]:
    """One online DSOM step on input ``x`` [dim] (the reference rule, see the module docstring).

    Args:
        static: map configuration (gives the position distances).
        state: current weights and running maximum of the squared input distances.
        x: input [dim], on any scale (distances are normalised by the running maximum).
        hyper: ``eps`` and ``eta`` are used.

    Returns:
        ``(new_state, winner)``; when ``x`` equals the winner's weights no unit moves (h = 0),
        though the running maximum still takes this input's distances into account.
    """
    w = state.weights
    x = x.astype(w.dtype)
    diff = _masked(state, x - w)  # [n, dim]; inactive dims 0, so they never move
    sq = jnp.sum(diff * diff, axis=-1)  # D [n]
    winner = jnp.argmin(sq).astype(jnp.int32)
    dist_max = jnp.maximum(state.dist_max.astype(w.dtype), jnp.max(sq))
    # M == 0 only when every unit sits on x: then D == 0 too and d = 0 (nothing moves).
    has_max = dist_max > 0
    d = _safe_sqrt(jnp.where(has_max, sq / jnp.where(has_max, dist_max, 1.0), 0.0))  # [n]
    d_win = d[winner]
    pos_d2 = jnp.asarray(topology(static).dist, w.dtype)[winner] ** 2  # [n]
    exact = d_win <= 0
    # The double where keeps both the value and its gradient NaN-free when x == w_s.
    width2 = jnp.maximum(hyper.eta**2 * jnp.where(exact, 1.0, d_win**2), jnp.finfo(w.dtype).tiny)
    h = jnp.where(exact, 0.0, jnp.exp(-pos_d2 / width2))
    new_w = w + hyper.eps * (d * h)[:, None] * diff
    return state.replace(weights=new_w, dist_max=dist_max), winner


def dsom_fit(
    static: DSOMStatic, state: DSOMState, xs: Array, hyper: DSOMHyper
) -> tuple[DSOMState, Array]:
    """Present the inputs ``xs`` [T, dim] in order, one DSOM step each (``lax.scan``).

    Returns:
        ``(final_state, winners [T])``.
    """

    def dsom_fit_step(s: DSOMState, x: Array) -> tuple[DSOMState, Array]:
        return dsom_update(static, s, x, hyper)

    return jax.lax.scan(dsom_fit_step, state, xs)


def dsom_activity(static: DSOMStatic, state: DSOMState, x: Array, hyper: DSOMHyper) -> Array:
    """Normalised Gaussian activity of the units for input ``x`` (see module docstring).

    Args:
        static: map configuration (unused; kept so every DSOM function has one signature).
        state: current weights.
        x: input [dim].
        hyper: ``sigma`` is used.

    Returns:
        [n_units] non-negative features that sum to 1; the winner has the largest.
    """
    del static
    w = state.weights
    d2 = _sq_dist(state, x.astype(w.dtype) - w)
    two_s2 = jnp.maximum(2.0 * hyper.sigma**2, jnp.finfo(w.dtype).tiny)
    return jax.nn.softmax(-d2 / two_s2)


def quantization_error(state: DSOMState, xs: Array) -> Array:
    """Mean Euclidean distance from each input of ``xs`` [N, dim] to its winner's weights."""
    d2 = _sq_dist(state, xs[:, None, :] - state.weights[None])
    return jnp.mean(_safe_sqrt(jnp.min(d2, axis=-1)))


def distortion(state: DSOMState, xs: Array) -> Array:
    """Mean squared distance from each input of ``xs`` [N, dim] to its winner's weights."""
    d2 = _sq_dist(state, xs[:, None, :] - state.weights[None])
    return jnp.mean(jnp.min(d2, axis=-1))


def topographic_error(static: DSOMStatic, state: DSOMState, xs: Array) -> Array:
    """Fraction of inputs whose best and second-best units are not map neighbours.

    Neighbours are lattice neighbours (grids: chain / 4-neighbourhood) or graph edges (small
    world). 0 means the map folds without tearing on this data.
    """
    d2 = _sq_dist(state, xs[:, None, :] - state.weights[None])
    _, best2 = jax.lax.top_k(-d2, 2)  # [N, 2]
    adj = jnp.asarray(topology(static).adjacency)
    return jnp.mean(1.0 - adj[best2[:, 0], best2[:, 1]].astype(jnp.float32))


def extend_input_dim(
    static: DSOMStatic, state: DSOMState, new_columns: Array
) -> tuple[DSOMStatic, DSOMState]:
    """Perceptual growth by extension: append input dimensions to every weight vector.

    The old columns are kept bit for bit, so each unit's projection on the previous perceptual
    space is unchanged (paper, Section 3, first solution). The running maximum ``dist_max`` is
    carried over: restarting it at 0 would rescale every normalised distance at once (the next
    input's farthest unit would get ``d = 1`` again), while the carried one only grows as the
    larger inputs come.

    Args:
        static: old configuration.
        state: old weights [n, dim].
        new_columns: [n, extra] values of the new coordinates (e.g. a constant, or uniform noise).

    Returns:
        ``(static with dim + extra, state with weights [n, dim + extra])``.
    """
    w = state.weights
    extra = jnp.asarray(new_columns, w.dtype)
    if extra.ndim != 2 or extra.shape[0] != w.shape[0]:
        raise ValueError(f"new_columns must be [{w.shape[0]}, extra], got {extra.shape}")
    new_static = dataclasses.replace(static, dim=static.dim + extra.shape[1])
    return new_static, state.replace(weights=jnp.concatenate([w, extra], axis=1))


def clone_input_dims(
    static: DSOMStatic, state: DSOMState, sources: tuple[int, ...]
) -> tuple[DSOMStatic, DSOMState]:
    """Perceptual growth by cloning: new coordinate ``j`` copies old coordinate ``sources[j]``.

    Old coordinates are unchanged (so is the old projection). Pair it with ``clone_obs`` using the
    same ``sources`` to feed small perceptions to a map of the larger size: an input equal to a
    unit's old weights then stays at distance 0 from that unit (paper, Section 3, second solution).
    """
    idx = np.asarray(sources, dtype=np.int32)
    if idx.size and (idx.min() < 0 or idx.max() >= static.dim):
        raise ValueError(f"sources {sources} out of range for dim={static.dim}")
    return extend_input_dim(static, state, state.weights[:, idx])


def clone_obs(x: Array, sources: tuple[int, ...]) -> Array:
    """Pad a perception ``x`` [..., dim] with the clones ``x[..., sources]`` (see above)."""
    return jnp.concatenate([x, x[..., np.asarray(sources, dtype=np.int32)]], axis=-1)
