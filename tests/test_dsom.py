"""DSOM: learning on uniform 2-D data, the x == w_s guard, topologies, metrics, growth, vmap."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from homing_jax.learners.dsom import (
    DSOMHyper,
    DSOMStatic,
    clone_input_dims,
    clone_obs,
    distortion,
    dsom_activity,
    dsom_fit,
    dsom_init,
    dsom_update,
    dsom_winner,
    extend_input_dim,
    hop_distances,
    quantization_error,
    small_world_adjacency,
    topographic_error,
    topology,
)

GRID = DSOMStatic(n_units=16, dim=2, topology="grid2d")
N_SEEDS = 8
N_STEPS = 1000
# Distortion of the best 16-point quantiser of the unit square (a 4x4 lattice): 2 * (1/4)^2 / 12.
LATTICE_DISTORTION = 2 * 0.25**2 / 12


def _train_uniform(key, hyper, corner):
    """Train from uniform (or squeezed into [0, 0.1]^2) weights; return metrics before/after."""
    init_key, data_key = jax.random.split(key)
    state0 = dsom_init(init_key, GRID)
    state0 = state0.replace(weights=jnp.where(corner, 0.1, 1.0) * state0.weights)
    xs = jax.random.uniform(data_key, (N_STEPS, 2))
    state1, winners = dsom_fit(GRID, state0, xs, hyper)
    ev = jax.random.uniform(jax.random.key(99), (1000, 2))
    return {
        "distortion": jnp.stack([distortion(state0, ev), distortion(state1, ev)]),
        "qe": jnp.stack([quantization_error(state0, ev), quantization_error(state1, ev)]),
        "topo": jnp.stack(
            [topographic_error(GRID, state0, ev), topographic_error(GRID, state1, ev)]
        ),
        "finite": jnp.all(jnp.isfinite(state1.weights)),
    }


@pytest.fixture(scope="module")
def trained():
    """One compile: vmapped over seeds and over 3 (hyper, init) settings."""
    hypers = DSOMHyper(
        eps=jnp.array([0.5, 0.5, 0.5]), eta=jnp.array([1.0, 1.0, 2.0]), sigma=jnp.full(3, 0.15)
    )
    corner = jnp.array([False, True, False])
    keys = jax.random.split(jax.random.key(0), N_SEEDS)
    run = jax.vmap(jax.vmap(_train_uniform, (0, None, None)), (None, 0, 0))
    out = jax.jit(run)(keys, hypers, corner)
    return jax.tree.map(np.asarray, out)  # leaves [3 settings, N_SEEDS, ...]


def test_dsom_lowers_distortion_on_uniform_data(trained):
    d = trained["distortion"][0]  # paper values eps=0.5, eta=1, uniform init
    assert trained["finite"].all()
    assert (d[:, 1] < 0.9 * d[:, 0]).all(), d
    # Measured 0.012-0.0165 over these seeds: within 1.6x of the optimal lattice (0.0104).
    assert (d[:, 1] < 1.75 * LATTICE_DISTORTION).all(), d
    assert (trained["qe"][0][:, 1] < trained["qe"][0][:, 0]).all()


def test_dsom_unfolds_from_a_corner(trained):
    d = trained["distortion"][1]
    assert (d[:, 0] > 0.45).all()  # everything squeezed into [0, 0.1]^2
    assert (d[:, 1] < 1.75 * LATTICE_DISTORTION).all(), d


def test_stiff_dsom_untangles(trained):
    topo = trained["topo"][2]  # eta = 2: a stiffer map orders itself
    assert (topo[:, 0] > 0.5).all(), topo
    assert (topo[:, 1] < 0.1).all(), topo


def test_exact_match_gives_no_nan_and_no_move():
    state = dsom_init(jax.random.key(1), GRID)
    x = state.weights[5]
    hyper = DSOMHyper()
    new, winner = dsom_update(GRID, state, x, hyper)
    assert int(winner) == 5
    assert np.array_equal(np.asarray(new.weights), np.asarray(state.weights))  # h = 0

    def loss(w, x):
        out, _ = dsom_update(GRID, state.replace(weights=w), x, hyper)
        return jnp.sum(out.weights**2) + jnp.sum(dsom_activity(GRID, out, x, hyper))

    gw, gx = jax.jit(jax.grad(loss, argnums=(0, 1)))(state.weights, x)
    assert np.isfinite(np.asarray(gw)).all() and np.isfinite(np.asarray(gx)).all()


@pytest.mark.parametrize("n, nb_link, seed", [(64, 1, 0), (16, 2, 3), (16, 3, 7), (7, 6, 1)])
def test_small_world_graph(n, nb_link, seed):
    static = DSOMStatic(n_units=n, dim=3, topology="small_world", nb_link=nb_link, graph_seed=seed)
    adj = small_world_adjacency(static)
    assert (adj.sum(axis=1) >= nb_link).all()
    assert np.array_equal(adj, adj.T) and not adj.diagonal().any()
    hops = hop_distances(adj)
    assert np.isfinite(hops).all()  # connected
    topo = topology(static)
    assert np.array_equal(topo.dist, topo.dist.T)
    assert np.allclose(topo.dist.diagonal(), 0.0) and topo.dist.max() == 1.0
    # Neighbours are one hop: the smallest non-zero normalised distance.
    assert np.allclose(topo.dist[adj], 1.0 / hops.max())


def test_small_world_has_shortcuts_and_depends_on_seed():
    a = small_world_adjacency(DSOMStatic(64, 3, "small_world", 1, graph_seed=0))
    b = small_world_adjacency(DSOMStatic(64, 3, "small_world", 1, graph_seed=1))
    assert not np.array_equal(a, b)
    assert hop_distances(a).max() < 32  # shorter than the bare ring's diameter


def test_grid_positions_span_unit_interval():
    line = topology(DSOMStatic(16, 2, "grid1d"))
    assert line.dist.max() == 1.0 and np.isclose(line.dist[0, 1], 1 / 15)
    square = topology(GRID)
    assert np.isclose(square.dist.max(), np.sqrt(2)) and np.isclose(square.dist[0, 1], 1 / 3)
    assert square.adjacency.sum() == 2 * 2 * 4 * 3  # 24 undirected lattice edges
    with pytest.raises(ValueError, match="known"):
        DSOMStatic(topology="hexagonal")


def test_activity_is_a_partition_of_unity_peaked_at_winner():
    state = dsom_init(jax.random.key(2), GRID)
    x = jnp.array([0.3, 0.7])
    phi = dsom_activity(GRID, state, x, DSOMHyper(sigma=0.15))
    assert np.isclose(float(phi.sum()), 1.0, atol=1e-5) and (np.asarray(phi) >= 0).all()
    assert int(jnp.argmax(phi)) == int(dsom_winner(state, x))
    far = dsom_activity(GRID, state, jnp.array([50.0, -50.0]), DSOMHyper(sigma=0.01))
    assert np.isfinite(np.asarray(far)).all()  # no 0/0 far from every unit


def test_vmap_over_seeds_and_hyper():
    keys = jax.random.split(jax.random.key(3), 3)
    states = jax.jit(jax.vmap(dsom_init, (0, None)), static_argnums=1)(keys, GRID)
    w = np.asarray(states.weights)
    assert not np.allclose(w[0], w[1]) and not np.allclose(w[1], w[2])
    one = jax.tree.map(lambda a: a[0], states)
    x = jnp.array([0.5, 0.5])
    hypers = DSOMHyper(eps=jnp.array([0.0, 0.5]), eta=jnp.array([1.0, 1.0]), sigma=jnp.ones(2))
    update = jax.jit(jax.vmap(dsom_update, (None, None, None, 0)), static_argnums=0)
    moved, _ = update(GRID, one, x, hypers)
    assert np.array_equal(np.asarray(moved.weights[0]), np.asarray(one.weights))  # eps = 0
    assert not np.allclose(np.asarray(moved.weights[1]), np.asarray(one.weights))


def test_perceptual_growth_keeps_old_projection():
    state = dsom_init(jax.random.key(4), GRID)
    cols = jnp.full((16, 1), 0.5)
    big_static, big = extend_input_dim(GRID, state, cols)
    assert big_static.dim == 3 and big.weights.shape == (16, 3)
    assert np.array_equal(np.asarray(big.weights[:, :2]), np.asarray(state.weights))
    clone_static, cloned = clone_input_dims(GRID, state, (1, 0, 1))
    assert clone_static.dim == 5
    w, c = np.asarray(state.weights), np.asarray(cloned.weights)
    assert np.array_equal(c[:, :2], w) and np.array_equal(c[:, 2:], w[:, [1, 0, 1]])
    # An input equal to a unit's old weights, cloned the same way, still hits that unit exactly.
    x = clone_obs(state.weights[9], (1, 0, 1))
    assert int(dsom_winner(cloned, x)) == 9
    assert float(quantization_error(cloned, x[None])) == 0.0
