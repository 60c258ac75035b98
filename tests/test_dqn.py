"""DQN: probe tasks with known Q-values, hand-computed targets, networks, save/restore."""

from __future__ import annotations

import chex
import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

from homing_jax.learners.base import NStepTransition, Transition
from homing_jax.learners.dqn import (
    DQN,
    DQNHyper,
    DQNStatic,
    compute_targets,
    load_params_bytes,
    params_to_bytes,
    q_values,
)
from homing_jax.learners.networks import make_network, network_names, register_network

GAMMA = 0.9
MLP = dict(network="mlp", network_kwargs={"hidden_sizes": (16,)}, obs_dtype="float32")
PROBE = DQN(DQNStatic(obs_shape=(2,), num_actions=3, loss="huber", **MLP))
S0, S1 = [1.0, 0.0], [0.0, 1.0]


def _hyper(**kw):
    base = dict(lr=1e-2, gamma=GAMMA, epsilon=0.1, tau=0.1, target_period=20, huber_delta=100.0)
    return DQNHyper(**{k: jnp.asarray(v) for k, v in {**base, **kw}.items()})


def _batch(obs, action, reward, next_obs, terminated, truncated=None):
    n = len(action)
    return Transition(
        obs=jnp.asarray(obs, jnp.float32),
        action=jnp.asarray(action, jnp.int32),
        reward=jnp.asarray(reward, jnp.float32),
        next_obs=jnp.asarray(next_obs, jnp.float32),
        terminated=jnp.asarray(terminated, bool),
        truncated=jnp.zeros(n, bool) if truncated is None else jnp.asarray(truncated, bool),
    )


@jax.jit
def _train(state, batch, hyper):
    def body(s, _):
        s, m = PROBE.update(jax.random.key(0), s, batch, hyper)
        return s, m["loss"]

    return jax.lax.scan(body, state, None, length=400)


def _fit(batch):
    state = PROBE.init(jax.random.key(1), _hyper())
    state, losses = _train(state, batch, _hyper())
    q = q_values(PROBE.static, state.params, jnp.asarray([S0, S1]))
    return np.asarray(q), np.asarray(losses)


def test_bandit_learns_rewards():
    r0, r1 = [1.0, -1.0, 0.5], [0.2, 0.3, -0.4]
    batch = _batch([S0] * 3 + [S1] * 3, [0, 1, 2] * 2, r0 + r1, [S0] * 3 + [S1] * 3, [True] * 6)
    q, losses = _fit(batch)
    np.testing.assert_allclose(q, [r0, r1], atol=0.03)
    assert losses[-1] < losses[0]


def test_two_state_chain_learns_discounted_values():
    # s0 -a-> s1 with reward r0[a]; s1 -a-> terminal with reward r1[a]
    r0, r1 = [0.0, 0.5, -0.5], [1.0, 0.0, -1.0]
    batch = _batch([S0] * 3 + [S1] * 3, [0, 1, 2] * 2, r0 + r1, [S1] * 6, [False] * 3 + [True] * 3)
    q, _ = _fit(batch)
    want_s0 = np.asarray(r0) + GAMMA * max(r1)  # = [0.9, 1.4, 0.4]
    np.testing.assert_allclose(q, [want_s0, r1], atol=0.05)


def test_terminated_does_not_bootstrap_but_truncated_does():
    state = PROBE.init(jax.random.key(2), _hyper())
    state = state.replace(target_params=PROBE.init(jax.random.key(3), _hyper()).params)
    nxt = [0.3, -0.7]
    batch = _batch(
        [S0] * 3,
        [0, 1, 2],
        [1.0, 1.0, 1.0],
        [nxt] * 3,
        [True, False, False],
        truncated=[False, True, False],
    )
    got = compute_targets(PROBE.static, state.params, state.target_params, batch, GAMMA)
    v = float(jnp.max(q_values(PROBE.static, state.target_params, jnp.asarray(nxt))))
    np.testing.assert_allclose(got, [1.0, 1.0 + GAMMA * v, 1.0 + GAMMA * v], rtol=1e-6)


def test_nstep_targets_use_per_row_discount():
    state = PROBE.init(jax.random.key(2), _hyper())
    state = state.replace(target_params=PROBE.init(jax.random.key(3), _hyper()).params)
    nxt = [0.3, -0.7]
    one = _batch([S0] * 4, [0, 1, 2, 0], [3.0, 2.0, 4.0, 1.0], [nxt] * 4,
                 [False, True, False, False], truncated=[False, False, True, False])  # fmt: skip
    disc = jnp.asarray([0.125, 0.25, 0.25, GAMMA], jnp.float32)
    nstep = NStepTransition(**{k: getattr(one, k) for k in one.__dataclass_fields__}, discount=disc)
    got = compute_targets(PROBE.static, state.params, state.target_params, nstep, GAMMA)
    v = float(jnp.max(q_values(PROBE.static, state.target_params, jnp.asarray(nxt))))
    np.testing.assert_allclose(
        got, [3.0 + 0.125 * v, 2.0, 4.0 + 0.25 * v, 1.0 + GAMMA * v], rtol=1e-6
    )
    # a discount of gamma gives the one-step target exactly
    plain = compute_targets(PROBE.static, state.params, state.target_params, one, GAMMA)
    assert float(got[3]) == float(plain[3])
    new, m = jax.jit(PROBE.update)(jax.random.key(0), state, nstep, _hyper())
    assert np.isfinite(float(m["loss"])) and int(new.step) == 1


def test_double_dqn_target_matches_hand_computation():
    static = DQNStatic(obs_shape=(2,), num_actions=3, double_dqn=True, **MLP)
    online = PROBE.init(jax.random.key(4), _hyper()).params
    target = PROBE.init(jax.random.key(5), _hyper()).params
    nxt = np.random.default_rng(0).normal(size=(8, 2))
    batch = _batch(nxt, [0] * 8, np.arange(8.0), nxt, [False] * 8)
    got = compute_targets(static, online, target, batch, GAMMA)
    a_star = np.argmax(q_values(static, online, batch.next_obs), -1)
    q_t = np.asarray(q_values(static, target, batch.next_obs))
    np.testing.assert_allclose(got, np.arange(8.0) + GAMMA * q_t[np.arange(8), a_star], rtol=1e-6)


def test_traced_lr_no_recompile_and_target_updates():
    update = jax.jit(chex.assert_max_traces(PROBE.update, n=1))  # new lr, target_period: no trace
    batch = _batch([S0, S1], [0, 1], [1.0, 0.0], [S1, S1], [True, True])
    s0 = PROBE.init(jax.random.key(6), _hyper())
    s_frozen, m = update(jax.random.key(0), s0, batch, _hyper(lr=0.0, huber_delta=1.0))
    chex.assert_trees_all_equal(s_frozen.params, s0.params)
    q = q_values(PROBE.static, s0.params, batch.obs)[jnp.arange(2), batch.action]
    td = np.asarray(q) - np.asarray(batch.reward)
    huber = np.where(np.abs(td) <= 1, 0.5 * td**2, np.abs(td) - 0.5)
    assert float(m["loss"]) == pytest.approx(huber.mean(), rel=1e-5)
    s1, _ = update(jax.random.key(0), s0, batch, _hyper(lr=1e-3, target_period=2))
    step = jax.tree.map(lambda a, b: jnp.max(jnp.abs(a - b)), s1.params, s0.params)
    assert max(jax.tree.leaves(step)) == pytest.approx(1e-3, rel=1e-3)  # Adam's first step
    assert update._cache_size() == 1, "a new learning rate must not recompile"
    chex.assert_trees_all_equal(s1.target_params, s0.params)
    s2, _ = update(jax.random.key(0), s1, batch, _hyper(lr=1e-3, target_period=2))
    chex.assert_trees_all_equal(s2.target_params, s2.params)
    reset = PROBE.reset_optimizer(s2)
    moments = (reset.opt_state.count, reset.opt_state.inner_state)
    assert all(float(jnp.abs(x).sum()) == 0 for x in jax.tree.leaves(moments))


def _reference_adam_run(learner, state, batch, hyper, tx, n):
    """``n`` DQN steps written out with a plain optax optimiser ``tx`` (the reference)."""
    from homing_jax.learners.dqn import _loss

    opt = tx.init(state.params)
    params, target = state.params, state.target_params
    for i in range(1, n + 1):
        y = compute_targets(learner.static, params, target, batch, hyper.gamma)
        grads = jax.grad(lambda p, y=y: _loss(learner.static, p, batch, y, hyper)[0])(params)
        updates, opt = tx.update(grads, opt, params)
        params = optax.apply_updates(params, updates)
        if i % int(hyper.target_period) == 0:
            target = params
    return params


@pytest.mark.parametrize("clip", [None, 0.5])
def test_injected_lr_matches_plain_optax_adam(clip):
    # The traced learning rate goes through optax.inject_hyperparams: for a fixed lr the
    # trajectory is that of optax.adam(lr) (with the same clip before it).
    learner = DQN(DQNStatic(obs_shape=(2,), num_actions=3, max_grad_norm=clip, **MLP))
    batch = _batch([S0, S1, S0], [0, 1, 2], [1.0, 0.0, -1.0], [S1, S1, S0], [True, False, False])
    hyper = _hyper(lr=3e-3, target_period=7, huber_delta=1.0)
    state = learner.init(jax.random.key(11), hyper)
    update = jax.jit(learner.update)
    s = state
    for _ in range(30):
        s, _ = update(jax.random.key(0), s, batch, hyper)
    adam = optax.adam(3e-3)
    tx = adam if clip is None else optax.chain(optax.clip_by_global_norm(clip), adam)
    want = _reference_adam_run(learner, state, batch, hyper, tx, 30)
    for a, b in zip(jax.tree.leaves(s.params), jax.tree.leaves(want), strict=True):
        np.testing.assert_allclose(a, b, atol=1e-6, rtol=0)
    assert float(s.opt_state.hyperparams["learning_rate"]) == pytest.approx(3e-3)


def test_vmapped_lr_sweep_matches_single_runs():
    batch = _batch([S0, S1], [0, 1], [1.0, 0.0], [S1, S1], [True, False])
    lrs = jnp.asarray([1e-3, 1e-2], jnp.float32)
    state = PROBE.init(jax.random.key(12), _hyper())

    def run(lr):
        return _train(state, batch, _hyper().replace(lr=lr))[0].params

    swept = jax.vmap(run)(lrs)
    for i, lr in enumerate(lrs):
        one = run(lr)
        for a, b in zip(jax.tree.leaves(swept), jax.tree.leaves(one), strict=True):
            np.testing.assert_allclose(a[i], b, atol=1e-6, rtol=0)


def test_polyak_target_update():
    learner = DQN(DQNStatic(obs_shape=(2,), num_actions=3, target_update="polyak", **MLP))
    s0 = learner.init(jax.random.key(7), _hyper())
    s0 = s0.replace(target_params=jax.tree.map(jnp.zeros_like, s0.params))
    batch = _batch([S0], [0], [1.0], [S1], [True])
    s1, _ = jax.jit(learner.update)(jax.random.key(0), s0, batch, _hyper(tau=0.25))
    want = jax.tree.map(lambda p: 0.25 * p, s1.params)
    for a, b in zip(jax.tree.leaves(s1.target_params), jax.tree.leaves(want), strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-6)


def test_vmapped_seeds_differ_and_batched_act():
    keys = jax.random.split(jax.random.key(8), 4)
    states = jax.jit(jax.vmap(PROBE.init, (0, None)))(keys, _hyper())
    kernels = np.asarray(states.params["params"]["Dense_0"]["kernel"])
    assert len({k.tobytes() for k in kernels}) == 4
    state = PROBE.init(jax.random.key(9), _hyper())
    obs = jnp.asarray(np.random.default_rng(1).normal(size=(64, 2)), jnp.float32)
    act = jax.jit(PROBE.act)
    eps = jnp.where(jnp.arange(64) < 32, 0.0, 1.0)  # per-row epsilon
    a = np.asarray(act(jax.random.key(0), state, obs, _hyper(), eps))
    greedy = np.asarray(act(jax.random.key(0), state, obs, _hyper(), jnp.zeros(64)))
    np.testing.assert_array_equal(greedy, np.asarray(PROBE.greedy(state, obs)))
    assert a.shape == (64,) and a.dtype == np.int32
    np.testing.assert_array_equal(a[:32], greedy[:32])
    assert not np.array_equal(a[32:], greedy[32:])
    other = np.asarray(act(jax.random.key(1), state, obs, _hyper(), eps))
    assert not np.array_equal(other[32:], a[32:]), "different keys, different random actions"


def test_uniform_init_and_save_restore():
    learner = DQN(
        DQNStatic(
            obs_shape=(2,),
            num_actions=3,
            network="mlp",
            obs_dtype="float32",
            network_kwargs={"hidden_sizes": [8], "weight_init": "uniform"},
        )
    )
    params = learner.init(jax.random.key(10), _hyper()).params
    leaves = np.concatenate([np.ravel(x) for x in jax.tree.leaves(params)])
    assert np.all(np.abs(leaves) <= 0.01) and np.std(leaves) > 1e-3
    data = params_to_bytes(params)
    assert isinstance(data, bytes)
    template = learner.init(jax.random.key(11), _hyper()).params
    restored = load_params_bytes(template, data)
    chex.assert_trees_all_equal(restored, params)
    state = learner.init(jax.random.key(12), _hyper(), params=restored)
    chex.assert_trees_all_equal(state.target_params, params)
    wrong = PROBE.init(jax.random.key(0), _hyper()).params  # hidden 16, not 8
    with pytest.raises(ValueError, match="shape"):
        load_params_bytes(wrong, data)


def test_nature_cnn_shapes_and_size_errors():
    learner = DQN(DQNStatic(obs_shape=(85, 84, 4), num_actions=5))
    shapes = jax.eval_shape(learner.init, jax.random.key(0), _hyper())
    assert shapes.params["params"]["Dense_0"]["kernel"].shape == (3136, 512)
    obs = jax.ShapeDtypeStruct((3, 85, 84, 4), jnp.uint8)
    q = jax.eval_shape(lambda p, o: q_values(learner.static, p, o), shapes.params, obs)
    assert q.shape == (3, 5) and q.dtype == jnp.float32
    with pytest.raises(ValueError, match="16x16 is too small"):
        DQNStatic(obs_shape=(16, 16, 4), num_actions=5)
    with pytest.raises(KeyError, match="unknown network 'resnet'; known: .*mlp, nature_cnn"):
        make_network("resnet", (84, 84, 4), 5)
    with pytest.raises(ValueError, match="already registered"):
        register_network("mlp", lambda shape, n: nn.Dense(n))
    assert {"mlp", "nature_cnn"} <= set(network_names())


def test_nature_cnn_never_sees_row_85():
    # VALID stride-4 8x8 windows cover rows 0..83 of 85: a bottom lidar row is invisible.
    net = make_network("nature_cnn", (85, 84, 4), 5, features=(2, 2, 2), hidden=4)
    x = jnp.asarray(np.random.default_rng(2).integers(0, 255, (2, 85, 84, 4)), jnp.uint8)
    # constant weights: no random init to compile, and every visible pixel moves the output
    shapes = jax.eval_shape(net.init, jax.random.key(0), x)
    params = jax.tree.map(lambda s: jnp.full(s.shape, 0.01, s.dtype), shapes)
    apply = jax.jit(net.apply)
    np.testing.assert_array_equal(apply(params, x), apply(params, x.at[:, 84].set(0)))
    assert not np.array_equal(apply(params, x), apply(params, x.at[:, 0].set(0)))
