"""The functional env protocol: vmapped, reproducible, autoresetting, compiled once."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from sensor_helpers import jit_quick

N, T = 3, 6


@pytest.fixture(scope="module")
def rollout(homing_env):
    env = homing_env
    hyper = env.default_hyper()
    model = env.scene.mjx_model

    def run(key, actions, hyper, model, model_axis):
        keys = jax.random.split(key, N)
        state, ts0 = jax.vmap(env.reset, (0, None, model_axis))(keys, hyper, model)

        def body(state, xs):
            k, a = xs
            state, ts = jax.vmap(env.step, (0, 0, 0, None, model_axis))(
                jax.random.split(k, N), state, a, hyper, model
            )
            return state, ts

        _, tss = jax.lax.scan(body, state, (jax.random.split(key, T), actions))
        return ts0, tss

    fn = jit_quick(run, static_argnums=4)
    return env, hyper, model, fn


def _actions(env, const=None):
    if const is not None:
        return jnp.full((T, N), const, jnp.int32)
    return jax.random.randint(jax.random.PRNGKey(7), (T, N), 0, env.num_actions)


def test_reset_spawns_distinct_sites_and_keys_differ(rollout):
    env, hyper, model, fn = rollout
    ts0, tss = fn(jax.random.PRNGKey(0), _actions(env), hyper, model, None)
    obs0 = np.asarray(ts0.obs)
    assert obs0.shape == (N, *env.obs_spec.shape)
    assert not np.allclose(obs0[0], obs0[1])  # different keys, different episodes
    assert (obs0[:, 0] > 0).all()  # target at a distinct site: distance > 0
    assert np.isfinite(np.asarray(tss.obs)).all()


def test_same_key_reproduces_and_no_recompile(rollout):
    env, hyper, model, fn = rollout
    a = _actions(env)
    _, t1 = fn(jax.random.PRNGKey(3), a, hyper, model, None)
    n_compiled = fn._cache_size()
    _, t2 = fn(jax.random.PRNGKey(3), a, hyper, model, None)
    np.testing.assert_array_equal(np.asarray(t1.obs), np.asarray(t2.obs))
    _, t3 = fn(jax.random.PRNGKey(4), a, hyper.replace(speed_m_s=0.15), model, None)
    assert fn._cache_size() == n_compiled  # new key and new traced hyper: same program
    assert not np.allclose(np.asarray(t1.obs), np.asarray(t3.obs))


@pytest.fixture(scope="module")
def reset(homing_env):
    """One compiled reset for the single-env tests below. Their envs differ from
    ``homing_env`` only in ``max_steps`` and ``autoreset``, which reset never reads; and its
    state is committed to a device, as a stepped one is, so each jitted step compiles once."""
    return jit_quick(homing_env.reset)


@pytest.fixture(scope="module")
def short_env(homing_env):
    from homing_jax.tasks.homing import HomingStatic, HomingTask

    env = HomingTask(homing_env.scene, HomingStatic(max_steps=3, reward="simple"))
    return env, jit_quick(env.step)


def _leaves_equal(a, b):
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def test_truncation_and_next_step_autoreset(short_env, reset):
    env, step = short_env
    assert env.static.autoreset == "next_step"
    hyper = env.default_hyper().replace(speed_m_s=0.0)  # turn in place: never terminal
    model = env.scene.mjx_model
    state, ts = reset(jax.random.PRNGKey(0), hyper, model)
    assert bool(ts.first) and not bool(state.done)
    for i in range(2):
        state, ts = step(jax.random.PRNGKey(i), state, jnp.int32(2), hyper, model)
        assert not bool(ts.done) and not bool(ts.first) and int(state.step) == i + 1
    state, ts = step(jax.random.PRNGKey(2), state, jnp.int32(2), hyper, model)
    assert bool(ts.truncated) and not bool(ts.terminated) and not bool(ts.first)
    assert float(ts.metrics["episode_return"]) == pytest.approx(-3.0)
    # the episode's last observation, of the state kept until the next call resets it
    assert bool(state.done) and int(state.step) == 3
    last = np.asarray(env.observe(None, model, state.data, state.task, hyper))
    np.testing.assert_array_equal(np.asarray(ts.obs), np.asarray(ts.final_obs))
    np.testing.assert_allclose(np.asarray(ts.obs), last, rtol=1e-6)
    # the reset call: the action is ignored, nothing is rewarded or counted
    k = jax.random.PRNGKey(3)
    s_a, t_a = step(k, state, jnp.int32(0), hyper, model)
    s_b, t_b = step(k, state, jnp.int32(4), hyper, model)
    _leaves_equal((s_a, t_a), (s_b, t_b))
    assert bool(t_a.first) and not bool(t_a.done) and float(t_a.reward) == 0.0
    assert all(float(v) == 0.0 for v in t_a.metrics.values())
    assert int(s_a.step) == 0 and float(s_a.episode_return) == 0.0 and not bool(s_a.done)
    fresh = np.asarray(env.observe(None, model, s_a.data, s_a.task, hyper))
    np.testing.assert_allclose(np.asarray(t_a.obs), fresh, rtol=1e-6)
    assert not np.allclose(np.asarray(t_a.obs), last)  # a new spawn
    s_c, t_c = step(jax.random.PRNGKey(4), s_a, jnp.int32(2), hyper, model)
    assert not bool(t_c.first) and int(s_c.step) == 1 and float(t_c.reward) == -1.0


def test_truncation_and_same_step_autoreset(homing_env, reset):
    from homing_jax.tasks.homing import HomingStatic, HomingTask

    static = HomingStatic(max_steps=3, reward="simple", autoreset="same_step")
    env = HomingTask(homing_env.scene, static)
    step = jit_quick(env.step)
    hyper = env.default_hyper().replace(speed_m_s=0.0)
    model = env.scene.mjx_model
    state, _ = reset(jax.random.PRNGKey(0), hyper, model)
    for i in range(2):
        state, ts = step(jax.random.PRNGKey(i), state, jnp.int32(2), hyper, model)
        assert not bool(ts.done) and int(state.step) == i + 1
    state, ts = step(jax.random.PRNGKey(2), state, jnp.int32(2), hyper, model)
    assert bool(ts.truncated) and not bool(ts.terminated) and bool(ts.first)
    assert int(state.step) == 0 and float(state.episode_return) == 0.0 and not bool(state.done)
    assert float(ts.metrics["episode_return"]) == pytest.approx(-3.0)
    # final_obs is the old episode's last observation, obs the new episode's first
    assert not np.allclose(np.asarray(ts.obs), np.asarray(ts.final_obs))
    fresh = np.asarray(env.observe(None, model, state.data, state.task, hyper))
    np.testing.assert_allclose(np.asarray(ts.obs), fresh, rtol=1e-6)


def test_collision_terminates_with_penalty(short_env, reset):
    from mujoco import mjx

    from homing_jax.sim.robot import set_pose

    env, step = short_env
    hyper = env.default_hyper()
    model = env.scene.mjx_model
    state, _ = reset(jax.random.PRNGKey(0), hyper, model)

    @jit_quick
    def place(data):
        d = set_pose(data, env.info, jnp.float32(3.7), jnp.float32(0.0), jnp.float32(0.0), 0.0)
        return mjx.kinematics(model, d)

    state = state.replace(data=place(state.data))
    state, ts = step(jax.random.PRNGKey(0), state, jnp.int32(2), hyper, model)
    assert bool(ts.terminated) and not bool(ts.truncated)
    assert float(ts.metrics["collision"]) == 1.0 and float(ts.reward) == -100.0


def test_vmap_over_models(rollout):
    """Per-env physics through in_axes: env 1's left wheel is geared 2:1, so it veers right."""
    env, hyper, model, fn = rollout
    batched = jax.tree.map(lambda x: jnp.stack([x] * N), model)
    gear = batched.actuator_gear.at[1, env.info.actuators[0], 0].set(0.5)
    a = _actions(env, const=2)  # straight ahead
    _, t_same = fn(jax.random.PRNGKey(5), a, hyper, batched, 0)
    _, t_var = fn(jax.random.PRNGKey(5), a, hyper, batched.replace(actuator_gear=gear), 0)
    w_same = np.asarray(t_same.final_obs)[0, :, 4]
    w_var = np.asarray(t_var.final_obs)[0, :, 4]
    assert w_same[0] == pytest.approx(w_var[0], abs=1e-5)  # env 0 unchanged
    assert abs(w_same[1]) < 0.02 and w_var[1] < -0.2  # env 1 turns clockwise
