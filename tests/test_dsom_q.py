"""Linear Q layer and the DSOM-Q learner on tiny probes with known answers."""

from __future__ import annotations

import dataclasses

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from homing_jax.learners.base import Transition
from homing_jax.learners.dsom import DSOMStatic
from homing_jax.learners.dsom_q import DSOMQ, DSOMQHyper, DSOMQStatic
from homing_jax.learners.linear_q import (
    LinearQState,
    epsilon_greedy,
    grow_actions,
    linear_q_init,
    masked_argmax,
    q_values,
    td_target,
    td_update,
)

GAMMA = 0.9
# Probe MDP, 2 states x 2 actions, (s, a) -> (s', r, terminated):
#   (0, 0) -> (1, 0, F)   (0, 1) -> (-, 1, T)   (1, 0) -> (-, 2, T)   (1, 1) -> (0, 0, F)
# V(1) = max(2, g V(0)), V(0) = max(1, g V(1)) with g = 0.9 gives V(1) = 2, V(0) = 1.8, so
# Q*(0, .) = (g * 2, 1) = (1.8, 1) and Q*(1, .) = (2, g * 1.8) = (2, 1.62).
NEXT = jnp.array([[1, 0], [1, 0]])
REWARD = jnp.array([[0.0, 1.0], [2.0, 0.0]])
TERM = jnp.array([[False, True], [True, False]])
Q_STAR = np.array([[GAMMA * 2.0, 1.0], [2.0, GAMMA * 1.8]])

SMALL = DSOMQStatic(dsom=DSOMStatic(n_units=16, dim=3, topology="small_world", nb_link=1))
LEARNER = DSOMQ(SMALL)
# Shared compiled entry points: compiling (mostly the PRNG) dominates these tests' time on CPU.
_init = jax.jit(LEARNER.init)
_update = jax.jit(LEARNER.update)


@jax.jit
def _learn_probe(key):
    eye = jnp.eye(2)
    all_allowed = jnp.ones(2, bool)

    def probe_step(q, k):
        s, a = jax.random.randint(k, (2,), 0, 2)  # uniform behaviour: off-policy Q-learning
        q, _ = td_update(
            q, eye[s], a, REWARD[s, a], eye[NEXT[s, a]], TERM[s, a], all_allowed, 0.1, GAMMA
        )
        return q, None

    q, _ = jax.lax.scan(probe_step, linear_q_init(2, 2), jax.random.split(key, 3000))
    return jnp.stack([q_values(q, eye[0]), q_values(q, eye[1])])


def test_linear_q_learns_probe_mdp():
    q = np.asarray(_learn_probe(jax.random.key(0)))
    np.testing.assert_allclose(q, Q_STAR, atol=1e-2)


def test_terminated_stops_bootstrap_truncated_does_not():
    q = LinearQState(w=jnp.array([[1.0, 0.0], [0.0, 3.0]]), b=jnp.zeros(2))
    phi, next_phi = jnp.array([1.0, 0.0]), jnp.array([0.0, 1.0])  # Q(s) = (1, 0), Q(s') = (0, 3)
    mask = jnp.ones(2, bool)
    _, d_term = td_update(q, phi, 0, 0.5, next_phi, True, mask, 0.1, GAMMA)
    _, d_trunc = td_update(q, phi, 0, 0.5, next_phi, False, mask, 0.1, GAMMA)
    assert np.isclose(float(d_term), 0.5 - 1.0)
    assert np.isclose(float(d_trunc), 0.5 + GAMMA * 3.0 - 1.0)
    # The bootstrap max skips masked actions even when they have the largest value.
    only_first = jnp.array([True, False])
    assert np.isclose(float(td_target(jnp.array([0.0, 3.0]), 0.5, False, only_first, GAMMA)), 0.5)


def test_td_update_is_semi_gradient_descent():
    key_w, key_p = jax.random.split(jax.random.key(1))
    q = LinearQState(w=jax.random.normal(key_w, (3, 4)), b=jnp.array([0.1, -0.2, 0.3]))
    phi, next_phi = jax.random.uniform(key_p, (2, 4))
    mask = jnp.array([True, True, False])
    args = (1, 0.7, next_phi, False, mask)

    @jax.jit
    def step_and_grad(p):
        def half_sq(p):
            return 0.5 * td_update(p, phi, *args, 0.05, GAMMA)[1] ** 2  # target: stop_gradient

        return td_update(p, phi, *args, 0.05, GAMMA), jax.grad(half_sq)(p)

    (new, delta), grad = step_and_grad(q)
    np.testing.assert_allclose(new.w, q.w - 0.05 * grad.w, rtol=1e-6)
    np.testing.assert_allclose(new.b, q.b - 0.05 * grad.b, rtol=1e-6)
    assert float(delta) != 0.0


def test_action_mask_is_respected():
    mask = jnp.array([True, False, True, False, True])
    q = jnp.array([0.0, 9.0, 1.0, 9.0, 0.5])  # masked actions look best
    keys = jax.random.split(jax.random.key(2), 3000)
    pick = jax.jit(jax.vmap(epsilon_greedy, (0, None, None, None)))
    for eps in (1.0, 0.25):
        actions = np.asarray(pick(keys, q, mask, eps))
        assert not np.isin(actions, [1, 3]).any()
        counts = np.bincount(actions, minlength=5)
        assert (counts[[0, 2, 4]] > 0).all()
    assert int(masked_argmax(q, mask)) == 2
    # eps = 0.25: greedy 2 with prob 0.75 + 0.25 / 3.
    assert abs(counts[2] / 3000 - (0.75 + 0.25 / 3)) < 0.03


def test_grow_actions_keeps_old_outputs_and_copies_sources():
    key_w, key_b, key_p = jax.random.split(jax.random.key(3), 3)
    q = LinearQState(w=jax.random.normal(key_w, (5, 8)), b=jax.random.normal(key_b, (5,)))
    grown = grow_actions(q, {3: 0, 4: 1})
    phi = jax.random.uniform(key_p, (8,))
    before, after = np.asarray(q_values(q, phi)), np.asarray(q_values(grown, phi))
    np.testing.assert_array_equal(after[:3], before[:3])
    np.testing.assert_array_equal(grown.w[3], q.w[0])
    np.testing.assert_array_equal(grown.w[4], q.w[1])
    np.testing.assert_array_equal(np.asarray(grown.b)[3:], np.asarray(q.b)[:2])
    np.testing.assert_array_equal(after[3:], before[:2])
    with pytest.raises(ValueError):
        grow_actions(q, {3: 0, 0: 1})  # a source cannot also be grown


def _transitions(key, actions):
    """Random unit-cube transitions with the given actions, reward 1, never terminal."""
    n = len(actions)
    obs = jax.random.uniform(key, (n + 1, 3))
    return Transition(
        obs=obs[:-1],
        action=jnp.asarray(actions, jnp.int32),
        reward=jnp.ones(n),
        next_obs=obs[1:],
        terminated=jnp.zeros(n, bool),
        truncated=jnp.zeros(n, bool),
    )


def _run_updates(learner, hyper, key, transitions):
    def update_step(state, tr):
        return learner.update(key, state, tr, hyper)

    return jax.lax.scan(update_step, learner.init(key, hyper), transitions)


_run_updates_jit = jax.jit(_run_updates, static_argnums=0)


def test_developmental_switch_at_n_b():
    learner = DSOMQ(SMALL)
    actions = [0, 1, 0, 1, 0, 2, 2, 2]  # step 5 (the first grown one) takes stop, not a source
    hypers = jax.tree.map(lambda v: jnp.full(3, v), DSOMQHyper(eps_l=0.1, eps_l_after=0.01))
    hypers = hypers.replace(n_b=jnp.array([5.0, 3.0, jnp.inf]))
    trs = _transitions(jax.random.key(4), actions)
    run = jax.vmap(_run_updates, (None, 0, None, None))
    states, metrics = jax.jit(run, static_argnums=0)(learner, hypers, jax.random.key(5), trs)
    allowed, lr, grew = (np.asarray(metrics[k]) for k in ("num_allowed", "lr", "grew"))
    np.testing.assert_array_equal(allowed[0], [3, 3, 3, 3, 3, 5, 5, 5])
    np.testing.assert_allclose(lr[0], [0.1] * 5 + [0.01] * 3)
    np.testing.assert_array_equal(np.flatnonzero(grew[0]), [5])
    np.testing.assert_array_equal(np.flatnonzero(grew[1]), [3])
    assert not grew[2].any() and (allowed[2] == 3).all() and np.allclose(lr[2], 0.1)
    # n_b = 5: rows 3 and 4 were copied at step 5 and only "stop" (row 2) learned since then.
    w = np.asarray(states.q.w[0])
    np.testing.assert_array_equal(w[3], w[0])
    np.testing.assert_array_equal(w[4], w[1])
    assert np.abs(w[0]).sum() > 0 and np.abs(w[1]).sum() > 0
    assert np.asarray(states.mask[0]).all() and not np.asarray(states.mask[2])[3:].any()


def test_n_b_zero_is_the_direct_scenario():
    state = _init(jax.random.key(6), DSOMQHyper(n_b=0.0))
    assert bool(state.grown) and np.asarray(state.mask).all()


def test_terminated_and_truncated_transitions_differ():
    hyper = DSOMQHyper()
    key = jax.random.key(7)
    state = _init(key, hyper)
    state = state.replace(q=state.q.replace(b=jnp.array([1.0, 1.0, 1.0, 5.0, 5.0])))
    base = jax.tree.map(lambda a: a[0], _transitions(key, [1]))

    def q_after(terminated, truncated):
        tr = base.replace(terminated=jnp.bool_(terminated), truncated=jnp.bool_(truncated))
        return np.asarray(_update(key, state, tr, hyper)[0].q.w.sum(axis=1))

    plain, trunc, term = q_after(False, False), q_after(False, True), q_after(True, False)
    np.testing.assert_array_equal(plain, trunc)
    # Bootstrap: 1 + 0.9 * 1 (masked 5s ignored) - 1 vs terminal 1 - 1 = 0: the weights of
    # action 1 (features summing to 1; the bias b is held, not learned) move by 0.09 in all.
    np.testing.assert_allclose(trunc[1] - term[1], 0.1 * GAMMA * 1.0, rtol=1e-5)


def test_vmapped_seeds_give_different_trajectories():
    hyper = DSOMQHyper(eps_pi=0.5)
    n_seeds, n_steps = 3, 20

    @jax.jit
    @jax.vmap
    def act_update(key, state, o, o_next):
        a = LEARNER.act_one(key, state, o, hyper, hyper.eps_pi)
        tr = Transition(o, a, (a == 2).astype(jnp.float32), o_next, a == 2, jnp.bool_(False))
        return LEARNER.update(key, state, tr, hyper)[0], a

    # Per-seed keys for the map's init and for exploration; shared observations.
    seed_keys = jax.random.split(jax.random.key(8), (n_seeds, 2))
    states = jax.tree.map(lambda *x: jnp.stack(x), *(_init(k, hyper) for k in seed_keys[:, 0]))
    act_keys = jnp.stack([jax.random.split(k, n_steps) for k in seed_keys[:, 1]], axis=1)
    obs = jax.random.uniform(jax.random.key(80), (n_steps + 1, n_seeds, 3))
    actions = []
    for t in range(n_steps):  # a loop over one compiled step: compiling a scan costs more here
        states, a = act_update(act_keys[t], states, obs[t], obs[t + 1])
        actions.append(a)
    actions, w = np.stack(actions, axis=1), np.asarray(states.dsom.weights)
    assert not np.array_equal(actions[0], actions[1]) and not np.array_equal(actions[1], actions[2])
    assert not np.allclose(w[0], w[1]) and not np.allclose(w[1], w[2])
    assert (actions < 3).all()  # n_b = 5000: still the initial 3 actions


def test_update_compiles_once_per_static_config():
    @chex.assert_max_traces(n=1)  # a second trace (equal learners, new hyper) fails here
    def counted(learner, key, state, tr, hyper):
        return learner.update(key, state, tr, hyper)

    update = jax.jit(counted, static_argnums=0)
    trs = _transitions(jax.random.key(9), [0, 1, 2])
    for i in range(3):
        learner = DSOMQ(DSOMQStatic(dsom=SMALL.dsom))  # equal, not identical
        hyper = DSOMQHyper(eps_l=0.1 * (i + 1), n_b=float(i))
        state = learner.init(jax.random.key(i), hyper)
        update(learner, jax.random.key(i), state, jax.tree.map(lambda a, i=i: a[i], trs), hyper)
    assert update._cache_size() == 1


def test_dsom_q_learns_a_contextual_probe():
    """1-D input x, 2 actions, reward 1 for action [x > 0.5], every step terminal.

    So Q*(x, .) = (1, 0) left of 0.5 and (0, 1) right of it. Trained off-policy on 1000 uniform
    random (x, a) samples; over seeds 10..15 the largest error at |x - 0.5| >= 0.2 was 0.06-0.21.
    """
    static = DSOMQStatic(
        dsom=DSOMStatic(n_units=16, dim=1, topology="grid1d"),
        num_actions=2,
        initial_actions=(0, 1),
        growth=(),
    )
    learner = DSOMQ(static)
    hyper = DSOMQHyper(sigma=0.05, eps_l=0.2, n_b=jnp.inf)
    n = 1000
    key_x, key_a, key_init = jax.random.split(jax.random.key(10), 3)
    x = jax.random.uniform(key_x, (n, 1))
    a = jax.random.randint(key_a, (n,), 0, 2)
    trs = Transition(
        obs=x,
        action=a,
        reward=(a == (x[:, 0] > 0.5)).astype(jnp.float32),
        next_obs=x,
        terminated=jnp.ones(n, bool),
        truncated=jnp.zeros(n, bool),
    )
    state, _ = _run_updates_jit(learner, hyper, key_init, trs)
    test_x = jnp.concatenate([jnp.linspace(0.0, 0.3, 16), jnp.linspace(0.7, 1.0, 16)])[:, None]
    right = np.asarray(test_x[:, 0]) > 0.5
    q = np.asarray(jax.jit(jax.vmap(learner.q_values, (None, 0, None)))(state, test_x, hyper))
    q_star = np.stack([~right, right], axis=1).astype(np.float32)
    np.testing.assert_array_equal(q.argmax(axis=1), right.astype(int))
    assert np.abs(q - q_star).max() < 0.3, q


def test_grow_perception_keeps_map_and_q():
    hyper = DSOMQHyper()
    state = _init(jax.random.key(11), hyper)
    state = state.replace(q=state.q.replace(w=jnp.ones_like(state.q.w)))
    bigger, big_state = LEARNER.grow_perception(state, (1,))  # a 4th stripe cloned from B2
    assert bigger.static.dsom.dim == 4 and big_state.dsom.weights.shape == (16, 4)
    np.testing.assert_array_equal(big_state.dsom.weights[:, :3], state.dsom.weights)
    np.testing.assert_array_equal(big_state.dsom.weights[:, 3], state.dsom.weights[:, 1])
    np.testing.assert_array_equal(big_state.q.w, state.q.w)
    tr = Transition(jnp.full(4, 0.5), jnp.int32(0), 1.0, jnp.full(4, 0.4), False, False)
    new_state, _ = jax.jit(bigger.update)(jax.random.key(12), big_state, tr, hyper)
    assert np.isfinite(np.asarray(new_state.dsom.weights)).all()


def test_without_bias_an_update_moves_only_its_own_state():
    # One-hot features (states 0 and 1), Q = 0. The transition (s=0, a=1, r=1, terminal), rate
    # 0.5: delta = 1. With a bias, w[1, 0] and b[1] both step by 0.5, so Q(s=0, 1) = 1.0 and
    # the untouched state 1 moves too, Q(s=1, 1) = 0.5. Without (the paper's Q = w^T Phi),
    # Q(s=0, 1) = 0.5 and state 1 keeps 0.
    eye, mask = jnp.eye(2), jnp.ones(2, bool)
    q0 = linear_q_init(2, 2)
    with_b, d1 = td_update(q0, eye[0], 1, 1.0, eye[1], True, mask, 0.5, GAMMA)
    without, d2 = td_update(q0, eye[0], 1, 1.0, eye[1], True, mask, 0.5, GAMMA, bias=False)
    assert float(d1) == float(d2) == 1.0
    np.testing.assert_allclose(q_values(with_b, eye[0]), [0.0, 1.0])
    np.testing.assert_allclose(q_values(with_b, eye[1]), [0.0, 0.5])
    np.testing.assert_allclose(q_values(without, eye[0]), [0.0, 0.5])
    np.testing.assert_allclose(q_values(without, eye[1]), [0.0, 0.0])
    np.testing.assert_array_equal(without.b, q0.b)
    np.testing.assert_array_equal(without.w, with_b.w)


def test_dsom_q_defaults_are_the_papers_q_layer_and_the_chosen_sigma():
    assert DSOMQStatic().q_bias is False  # Q = w^T Phi(s)
    assert DSOMQHyper().sigma == 0.02  # open choice, docs/facing.md "The Q layer's features"
    hyper = DSOMQHyper(n_b=0.0, eps_l_after=0.1)
    t = Transition(
        obs=jnp.array([0.4, 0.9, 0.4]),
        action=jnp.int32(2),
        reward=jnp.float32(1.0),
        next_obs=jnp.array([0.4, 0.9, 0.4]),
        terminated=jnp.bool_(True),
        truncated=jnp.bool_(False),
    )
    for q_bias in (False, True):
        learner = DSOMQ(dataclasses.replace(SMALL, q_bias=q_bias))
        state = learner.init(jax.random.key(3), hyper)
        new, _ = learner.update(jax.random.key(4), state, t, hyper)
        # the only update: delta = 1 at rate eps_l_after 0.1 (n_b 0 grows at init)
        assert float(new.q.b[2]) == pytest.approx(0.1 if q_bias else 0.0)
        assert float(jnp.sum(new.q.w[2])) == pytest.approx(0.1, rel=1e-5)  # phi sums to 1
