"""DSOM: the reference rule against a NumPy implementation, learning on 2-D data, the x == w_s
guard, topologies, metrics, growth, vmap."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from homing_jax.learners.dsom import (
    DSOMHyper,
    DSOMState,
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
    # Measured 0.0118-0.0144 over these seeds: within 1.4x of the optimal lattice (0.0104).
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
    # Reference scaling: each axis in [0, 1], then / sqrt(2) so that the diagonal is 1.
    square = topology(GRID)
    assert np.isclose(square.dist.max(), 1.0) and np.isclose(square.dist[0, 15], 1.0)
    assert np.isclose(square.dist[0, 1], 1 / (3 * np.sqrt(2)))
    assert square.adjacency.sum() == 2 * 2 * 4 * 3  # 24 undirected lattice edges
    # A 2 x 4 grid: the short axis spans [0, 1] too (step 1 / sqrt(2)), the long one in thirds.
    oblong = topology(DSOMStatic(8, 2, "grid2d"))
    assert np.isclose(oblong.dist.max(), 1.0) and np.isclose(oblong.dist[0, 7], 1.0)
    assert np.isclose(oblong.dist[0, 4], 1 / np.sqrt(2))
    assert np.isclose(oblong.dist[0, 1], 1 / (3 * np.sqrt(2)))
    # A prime number of units is a single row: the chain's scaling, diagonal 1.
    row = topology(DSOMStatic(7, 2, "grid2d"))
    assert np.isclose(row.dist.max(), 1.0) and np.isclose(row.dist[0, 1], 1 / 6)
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
    state, _ = dsom_update(GRID, state, jnp.array([0.2, 0.9]), DSOMHyper())  # dist_max > 0
    big_static, big = extend_input_dim(GRID, state, cols)
    assert big_static.dim == 3 and big.weights.shape == (16, 3)
    assert float(state.dist_max) > 0 and float(big.dist_max) == float(state.dist_max)
    assert np.array_equal(np.asarray(big.weights[:, :2]), np.asarray(state.weights))
    clone_static, cloned = clone_input_dims(GRID, state, (1, 0, 1))
    assert clone_static.dim == 5 and float(cloned.dist_max) == float(state.dist_max)
    w, c = np.asarray(state.weights), np.asarray(cloned.weights)
    assert np.array_equal(c[:, :2], w) and np.array_equal(c[:, 2:], w[:, [1, 0, 1]])
    # An input equal to a unit's old weights, cloned the same way, still hits that unit exactly.
    x = clone_obs(state.weights[9], (1, 0, 1))
    assert int(dsom_winner(cloned, x)) == 9
    assert float(quantization_error(cloned, x[None])) == 0.0
    # The grown map learns in the larger space; the running maximum only grows.
    grown, _ = dsom_update(clone_static, cloned, jnp.full(5, 0.5), DSOMHyper())
    assert np.isfinite(np.asarray(grown.weights)).all()
    assert float(grown.dist_max) >= float(cloned.dist_max)


# --- The reference rule against an independent NumPy implementation --------------------------
# Rougier & Boniface's setting: an 8 x 8 grid, learning rate 0.1, elasticity 1.75 to 2, 2-D data.
SIDE = 8
MAP8 = DSOMStatic(n_units=SIDE * SIDE, dim=2, topology="grid2d")
REF_LRATE = 0.1
REF_STEPS = 20_000  # the reference figures' number of presentations
REF_SEEDS = 8
DISTRIBUTIONS = ("uniform", "ring", "normal")
ELASTICITIES = (1.0, 1.75, 2.0)


def _sample(rng, name, n):
    """``n`` points of the reference's 2-D test distributions."""
    if name == "uniform":
        return rng.uniform(0.0, 1.0, (n, 2))
    if name == "normal":
        return np.clip(rng.normal(0.5, 0.125, (n, 2)), 0.0, 1.0)
    # Uniform over the annulus 0.25 <= r <= 0.5 around (0.5, 0.5): r^2 is uniform.
    r = np.sqrt(rng.uniform(0.25**2, 0.5**2, n))
    theta = rng.uniform(0.0, 2.0 * np.pi, n)
    return 0.5 + np.stack([r * np.cos(theta), r * np.sin(theta)], axis=-1)


def _numpy_dsom(w0, xs, lrate, elasticity):
    """The published DSOM rule in float64 NumPy, batched over independent runs.

    Args:
        w0: [B, SIDE * SIDE, 2] initial weights (row-major grid).
        xs: [B, T, 2] samples, presented in order.
        lrate: learning rate.
        elasticity: [B] elasticities.

    Returns:
        ``(weights [B, SIDE * SIDE, 2], running max of the squared distances [B])``.
    """
    w = np.array(w0, dtype=np.float64)
    runs = np.arange(w.shape[0])
    row, col = np.divmod(np.arange(SIDE * SIDE), SIDE)
    grid = np.stack([row, col], axis=-1) / (SIDE - 1)  # each grid axis in [0, 1]
    grid_d2 = ((grid[:, None] - grid[None]) ** 2).sum(-1) / 2  # / #axes: the diagonal is 1
    top = np.zeros(w.shape[0])
    for t in range(xs.shape[1]):
        delta = xs[:, t, None, :] - w
        sq = (delta**2).sum(-1)
        win = sq.argmin(axis=1)
        top = np.maximum(top, sq.max(axis=1))
        d = np.sqrt(sq / top[:, None])
        width2 = (elasticity * d[runs, win]) ** 2
        with np.errstate(divide="ignore", invalid="ignore"):  # width 0: x on the winner
            h = np.exp(-grid_d2[win] / width2[:, None])
        h = np.where(width2[:, None] > 0, h, 0.0)
        w += lrate * (d * h)[..., None] * delta
    return w, top


def _orientation_flips(w):
    """Triangles whose orientation differs from the majority, per map (0: topologically ordered).

    Every grid cell (a, b; c, e) is cut into the triangles (a, b, c) and (e, c, b); on an ordered
    map the cross product of their edge vectors has the same sign everywhere.
    """
    g = np.asarray(w).reshape(-1, SIDE, SIDE, 2)
    a, b, c, e = g[:, :-1, :-1], g[:, :-1, 1:], g[:, 1:, :-1], g[:, 1:, 1:]

    def cross(u, v):
        return (u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]).reshape(len(g), -1)

    signs = np.sign(np.concatenate([cross(b - a, c - a), cross(c - e, b - e)], axis=1))
    return np.minimum((signs > 0).sum(1), (signs < 0).sum(1))


def _distortion_np(w, xs):
    return ((xs[:, :, None] - w[:, None]) ** 2).sum(-1).min(-1).mean(-1)


@jax.jit
def _fit_map8(w0, xs, eta):
    """Ours on a batch of runs: ``dsom_fit`` from given weights, vmapped."""

    def one(w, x, e):
        state = DSOMState(weights=w, dist_max=jnp.zeros((), w.dtype))
        out, _ = dsom_fit(MAP8, state, x, DSOMHyper(eps=REF_LRATE, eta=e))
        return out.weights, out.dist_max

    return jax.vmap(one)(w0.astype(jnp.float32), xs.astype(jnp.float32), eta)


@pytest.fixture(scope="module")
def reference_runs():
    """Every (distribution, elasticity, seed) from random init, ours and NumPy on the same data;
    plus ours at elasticity 1.75 from an ordered init. Leaves are [distribution, elasticity, seed].
    """
    shape = (len(DISTRIBUTIONS), len(ELASTICITIES), REF_SEEDS)
    init = np.stack(
        [np.random.default_rng([s, 99]).uniform(size=(SIDE * SIDE, 2)) for s in range(REF_SEEDS)]
    )
    data = np.stack(
        [
            np.stack(
                [_sample(np.random.default_rng([s, k]), name, REF_STEPS) for s in range(REF_SEEDS)]
            )
            for k, name in enumerate(DISTRIBUTIONS)
        ]
    )  # [distribution, seed, T, 2]
    evals = np.stack(
        [_sample(np.random.default_rng([1000, k]), n, 2000) for k, n in enumerate(DISTRIBUTIONS)]
    )
    w0 = np.broadcast_to(init, (*shape, SIDE * SIDE, 2)).reshape(-1, SIDE * SIDE, 2)
    xs = np.broadcast_to(data[:, None], (*shape, REF_STEPS, 2)).reshape(-1, REF_STEPS, 2)
    ev = np.broadcast_to(evals[:, None, None], (*shape, 2000, 2)).reshape(-1, 2000, 2)
    eta = np.broadcast_to(np.asarray(ELASTICITIES)[:, None], shape).reshape(-1)
    ref_w, _ = _numpy_dsom(w0, xs, REF_LRATE, eta)
    # Ordered init (the reference's "regular" one), elasticity 1.75, the same data.
    lin = np.linspace(0.0, 1.0, SIDE)
    ordered = np.stack(np.meshgrid(lin, lin, indexing="ij"), axis=-1).reshape(1, -1, 2)
    n_ord = len(DISTRIBUTIONS) * REF_SEEDS
    our_w, _ = _fit_map8(
        np.concatenate([w0, np.repeat(ordered, n_ord, axis=0)]),
        np.concatenate([xs, data.reshape(-1, REF_STEPS, 2)]),
        np.concatenate([eta, np.full(n_ord, 1.75)]),
    )
    our_w = np.asarray(our_w, np.float64)
    n = ref_w.shape[0]
    ev_ord = np.repeat(evals, REF_SEEDS, axis=0)
    return {
        "ours_distortion": _distortion_np(our_w[:n], ev).reshape(shape),
        "ref_distortion": _distortion_np(ref_w, ev).reshape(shape),
        "ours_flips": _orientation_flips(our_w[:n]).reshape(shape),
        "ref_flips": _orientation_flips(ref_w).reshape(shape),
        "ordered_flips": _orientation_flips(our_w[n:]).reshape(shape[0], REF_SEEDS),
        "ordered_distortion": _distortion_np(our_w[n:], ev_ord).reshape(shape[0], REF_SEEDS),
    }


def test_update_matches_the_numpy_reference_step_by_step():
    """300 steps on each distribution at elasticities 1 and 2: same weights and running max."""
    rng = np.random.default_rng(5)
    xs = np.stack([_sample(rng, name, 300) for name in DISTRIBUTIONS for _ in range(2)])
    w0 = rng.uniform(size=(len(xs), SIDE * SIDE, 2))
    eta = np.tile([1.0, 2.0], len(DISTRIBUTIONS))
    ref_w, ref_max = _numpy_dsom(w0, xs, REF_LRATE, eta)
    our_w, our_max = _fit_map8(w0, xs, eta)
    np.testing.assert_allclose(np.asarray(our_w), ref_w, atol=2e-5)
    np.testing.assert_allclose(np.asarray(our_max), ref_max, rtol=1e-5)
    # The running max is the largest squared unit-sample distance of the whole run (initial
    # weights included), here set by the first samples, when the map is still random.
    assert (ref_max > 0.5).all(), ref_max


def test_distortion_matches_the_numpy_reference(reference_runs):
    ours, ref = reference_runs["ours_distortion"], reference_runs["ref_distortion"]
    for k in (ELASTICITIES.index(1.75), ELASTICITIES.index(2.0)):
        ratio = ours[:, k] / ref[:, k]  # [distribution, seed]
        # Measured 0.985-1.001 per seed over all elasticities: float32 vs float64 only.
        assert (np.abs(ratio - 1.0) < 0.1).all(), (ELASTICITIES[k], ratio)
    # An ordered map on uniform data is close to the best 64-point quantiser (an 8 x 8 lattice,
    # 2 * (1/8)^2 / 12 = 0.0026): measured 0.0029-0.0030 at elasticity 1.75.
    uniform = ours[DISTRIBUTIONS.index("uniform"), ELASTICITIES.index(1.75)]
    flips = reference_runs["ours_flips"][DISTRIBUTIONS.index("uniform"), ELASTICITIES.index(1.75)]
    assert (uniform[flips == 0] < 1.25 * 2 * (1 / SIDE) ** 2 / 12).all(), uniform


def test_topological_order_needs_elasticity(reference_runs):
    """From random init, elasticity 1.75 orders most maps and 1.0 none (ours and the reference).

    Measured organised seeds out of 8 (uniform, ring, normal): 0/0/0 at 1.0 (26-49 of the 98
    triangles flipped), 7/6/5 at 1.75 and 8/8/7 at 2.0, the same seeds for both implementations.
    The others are twisted maps (about half the triangles flipped), which no later input undoes:
    the rule has no decaying schedule.
    """
    ours, ref = reference_runs["ours_flips"], reference_runs["ref_flips"]
    np.testing.assert_array_equal(ours == 0, ref == 0)
    loose, stiff = ELASTICITIES.index(1.0), ELASTICITIES.index(1.75)
    assert (ours[:, loose] >= 20).all() and (ref[:, loose] >= 20).all(), ours[:, loose]
    organised = (ours[:, stiff] == 0).sum(axis=-1)  # per distribution
    assert (organised >= REF_SEEDS // 2).all(), organised
    # An ordered map stays ordered at 1.75 on every distribution and seed.
    assert (reference_runs["ordered_flips"] == 0).all(), reference_runs["ordered_flips"]
