"""gymnax interop both ways: our homing task as a gymnax env, gymnax CartPole as our task."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

gymnax = pytest.importorskip("gymnax")

from homing_jax.engine.trainer import TrainStatic, make_trainer  # noqa: E402
from homing_jax.interop.gymnax_env import (  # noqa: E402
    GymnaxEnv,
    GymnaxTask,
    batched,
    cartpole_task,
    legacy_step_api,
)
from homing_jax.learners.dqn import build_dqn  # noqa: E402


def test_homing_task_behind_the_gymnax_api(homing_env):
    env = GymnaxEnv(homing_env)
    params = env.default_params
    assert env.action_space(params).n == homing_env.num_actions
    space = env.observation_space(params)
    assert space.shape == tuple(homing_env.obs_spec.shape)
    reset, step = batched(env, 2)

    @jax.jit
    def run(key):
        obs, state = reset(key, params)
        actions = jnp.zeros((2,), jnp.int32)
        out = step(jax.random.fold_in(key, 1), state, actions, params)
        return obs, out

    obs, (obs1, _, reward, terminated, truncated, info) = run(jax.random.PRNGKey(0))
    assert obs.shape == (2, *space.shape) and obs1.shape == obs.shape
    assert reward.shape == terminated.shape == truncated.shape == (2,)
    assert {"terminated", "truncated", "final_observation", "discount"} <= set(info)
    live = ~np.asarray(terminated | truncated)
    final = np.asarray(info["final_observation"])
    np.testing.assert_array_equal(np.asarray(obs1)[live], final[live])


def test_gymnax_env_autoresets_in_the_same_call():
    # CartPole behind our protocol (next_step autoreset), then back behind gymnax's API
    # (same-call autoreset): an episode end must return the new episode's first obs.
    env = GymnaxEnv(cartpole_task())
    params = env.default_params
    assert params.max_steps_in_episode == 500

    @jax.jit
    def rollout(key):
        obs, state = env.reset(key, params)

        def body(c, k):
            s, _ = c
            o, s, r, te, tr, info = env.step(k, s, jnp.int32(0), params)  # always push left
            return (s, o), (o, te | tr, info["final_observation"], r)

        return jax.lax.scan(body, (state, obs), jax.random.split(key, 40))[1]

    obs, done, final, reward = rollout(jax.random.PRNGKey(1))
    assert bool(done.any()), "pushing left always ends a CartPole episode within 40 steps"
    i = int(np.argmax(np.asarray(done)))
    assert not np.allclose(obs[i], final[i])  # obs restarted, final_observation is the fall
    assert np.all(np.abs(np.asarray(obs[i])) < 0.05 + 1e-6)  # gymnax's reset range
    assert float(reward.sum()) == pytest.approx(40.0)
    legacy = legacy_step_api(env)
    _, state = legacy.reset(jax.random.PRNGKey(0), params)
    assert len(legacy.step(jax.random.PRNGKey(0), state, 0, params)) == 5


def test_gymnax_cartpole_trains_through_the_generic_trainer():
    task = cartpole_task()
    assert isinstance(task, GymnaxTask) and task.num_actions == 2
    learner = build_dqn(task.obs_spec, 2, network="mlp", network_kwargs={"hidden_sizes": (8,)})
    static = TrainStatic(n_envs=2, steps_per_chunk=40, n_chunks=2, replay_size=200,
                         batch_size=8, learning_starts=16, eval_in_chunk=True)  # fmt: skip
    trainer = make_trainer(task, learner, static, primary_metric="eval/return_mean")
    hyper = trainer.default_hyper()
    carry = jax.jit(trainer.init)(jax.random.PRNGKey(0), hyper)
    chunk = jax.jit(trainer.run_chunk)
    for _ in range(2):
        carry, m = chunk(carry, hyper)
    assert float(m["env_steps"][0]) == 160.0
    assert float(m["updates"][0]) > 0 and np.isfinite(float(m["loss"][0]))
    assert float(m["episodes"][0]) >= 1  # random-ish CartPole episodes last ~20 steps
    assert 8.0 <= float(m["eval/return_mean"][0]) <= 500.0
    ev = jax.jit(trainer.evaluate)(carry.learner, hyper, jax.random.PRNGKey(3))
    assert ev["returns"].shape == (100,)
    assert float(ev["return_min"]) >= 8.0  # an episode ends once the pole falls: >= 8 steps


def test_rejax_dqn_runs_on_our_adapter():
    rejax = pytest.importorskip("rejax")
    env = legacy_step_api(GymnaxEnv(cartpole_task()))
    algo = rejax.DQN.create(
        env=env, env_params=env.default_params, total_timesteps=256, eval_freq=128,
        fill_buffer=64, batch_size=16, buffer_size=256, skip_initial_evaluation=True,
    )  # fmt: skip
    algo = algo.replace(eval_callback=lambda algo, ts, rng: ts.global_step)
    _, steps = jax.jit(algo.train)(jax.random.PRNGKey(0))
    np.testing.assert_array_equal(np.asarray(steps), [128, 256])
