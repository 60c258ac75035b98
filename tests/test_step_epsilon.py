"""The step-based epsilon schedule (``strategy="linear_steps"``): linear from ``eps_start`` to
``eps_end`` over a fraction of the run's env steps, then held, against its closed form."""

from __future__ import annotations

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from homing_jax.engine.inert import inert_hyper, inert_static
from homing_jax.launch.generic_preset import train_static
from homing_jax.learners import exploration as ex


def closed_form(t, start=1.0, end=0.05, n=40):
    return start + (end - start) * np.minimum(np.asarray(t, float) / n, 1.0)


def test_linear_step_epsilon_is_its_closed_form():
    t = np.array([0, 10, 20, 39, 40, 41, 1000])
    got = ex.linear_step_epsilon(1.0, 0.05, jnp.asarray(t), 40)
    np.testing.assert_allclose(np.asarray(got), closed_form(t), rtol=1e-6)
    assert got.dtype == jnp.float32


def test_one_stream_steps_down_its_schedule_and_holds():
    st = ex.ExplorationStatic(strategy="linear_steps", fraction=0.5, total_steps=20)
    assert st.schedule_steps == 10
    hyper = ex.ExplorationHyper(eps_start=0.8, eps_end=0.1)
    state = ex.exploration_init(st, hyper)
    seen = [float(state.epsilon)]

    @jax.jit
    @chex.assert_max_traces(n=1)  # one compile serves every step of the schedule
    def step(s, done):
        return ex.exploration_step(st, hyper, s, 0.0, done, False, done, done)

    for i in range(14):  # episodes that end (with success) change nothing
        state = step(state, jnp.bool_(i % 3 == 0))
        seen.append(float(state.epsilon))
    np.testing.assert_allclose(seen, closed_form(np.arange(15), 0.8, 0.1, 10), rtol=1e-6)


def test_linear_steps_needs_the_run_length_and_a_fraction_in_range():
    with pytest.raises(ValueError, match="total_steps"):
        _ = ex.ExplorationStatic(strategy="linear_steps").schedule_steps
    with pytest.raises(ValueError, match="fraction"):
        ex.ExplorationStatic(strategy="linear_steps", fraction=0.0)


def test_generic_preset_sets_the_run_length():
    st = train_static({"n_envs": 2, "steps_per_chunk": 10, "n_chunks": 4,
                       "exploration": {"strategy": "linear_steps", "fraction": 0.5}})  # fmt: skip
    assert st.exploration.total_steps == 80 and st.exploration.schedule_steps == 40


def test_gymnax_task_trains_under_the_step_schedule():
    pytest.importorskip("gymnax")
    from homing_jax.engine.trainer import make_trainer
    from homing_jax.interop.gymnax_env import cartpole_task
    from homing_jax.learners.dqn import build_dqn

    task = cartpole_task()
    learner = build_dqn(task.obs_spec, 2, network="mlp", network_kwargs={"hidden_sizes": (8,)})
    static = train_static({"n_envs": 2, "steps_per_chunk": 10, "n_chunks": 4,
                           "replay_size": 100, "batch_size": 8, "learning_starts": 8,
                           "random_warmup": False, "exploration": {
                               "strategy": "linear_steps", "fraction": 0.5}})  # fmt: skip
    trainer = make_trainer(task, learner, static)
    hyper = trainer.default_hyper()
    carry = jax.jit(trainer.init)(jax.random.PRNGKey(0), hyper)
    chunk = jax.jit(trainer.run_chunk)
    means = []
    for _ in range(4):
        carry, m = chunk(carry, hyper)
        chex.assert_shape(m["epsilon"], (1,))  # the trainer contract: one point per chunk
        chex.assert_type(m["epsilon"], jnp.float32)
        means.append(float(m["epsilon"][0]))
    # iteration i acts at epsilon(2 i): 2 robots per iteration, L = 0.5 x 80 env steps
    want = [closed_form(2 * np.arange(c * 10, c * 10 + 10)).mean() for c in range(4)]
    np.testing.assert_allclose(means, want, rtol=1e-5)
    assert means[-1] == pytest.approx(0.05)  # held once the fraction is spent
    # the inert-key rule: what this schedule never reads is refused, not silently swept
    assert {"exploration.decay_lo", "exploration.decay_hi", "exploration.decay_half"} <= set(
        inert_hyper(trainer, None)
    )
    assert "stop_at_budget" in inert_static(trainer)
    assert {"exploration.n_episodes", "exploration.count_only_successes"} <= set(
        inert_static(trainer)
    )


def test_an_exploration_field_the_strategy_never_reads_is_refused():
    from homing_jax.errors import UserError
    from homing_jax.launch import overrides

    def generic(explore):
        train = {"n_envs": 2, "steps_per_chunk": 10, "n_chunks": 2, "exploration": explore}
        task = {"name": "homing", "scene": "room8", "obs": "lidar"}
        return overrides.resolve("generic", {"task": task, "train": train})

    with pytest.raises(UserError, match="'train.exploration.n_episodes' does not act"):
        generic({"strategy": "linear_steps", "n_episodes": 50})
    with pytest.raises(UserError, match="exploration.fraction is read only by strategy="):
        generic({"strategy": "episodic", "fraction": 0.2})
    trainer = generic({"strategy": "linear_steps", "fraction": 0.2})[0]  # both act
    assert trainer.static.exploration.schedule_steps == 8
