"""Epsilon and learning-rate schedules follow their documented formulas."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from homing_jax.learners.exploration import (
    ExplorationHyper,
    ExplorationStatic,
    action_decay_factor,
    adaptive_learning_rate,
    exploration_init,
    exploration_learning_rate,
    exploration_step,
    linear_episode_epsilon,
    reward_based_epsilon,
)

HYPER = ExplorationHyper()


def _step(static, state, reward=-1.0, term=False, trunc=False, collided=False, success=False):
    return exploration_step(static, HYPER, state, reward, term, trunc, collided, success)


def test_linear_matches_np_linspace_and_clamps():
    want = np.linspace(1.0, 0.05, 7)
    got = [float(linear_episode_epsilon(1.0, 0.05, i, 7)) for i in range(9)]
    np.testing.assert_allclose(got[:7], want, rtol=1e-6)
    assert got[7] == got[8] == pytest.approx(0.05)
    assert float(linear_episode_epsilon(0.5, 0.05, 3, 1)) == pytest.approx(0.5)


@pytest.mark.parametrize("count_only_successes", [True, False])
def test_episode_counter_modes(count_only_successes):
    static = ExplorationStatic("episodic", n_episodes=5, count_only_successes=count_only_successes)
    s = exploration_init(static, HYPER)
    s = _step(static, s, term=True, collided=True)  # collision ends an episode
    s = _step(static, s, trunc=True)  # time limit ends an episode
    s = _step(static, s, term=True, success=True)
    want = 1 if count_only_successes else 3
    assert int(s.episode) == want
    assert float(s.epsilon) == pytest.approx(np.linspace(1.0, 0.05, 5)[want])


def test_action_decay_numbers():
    static = ExplorationStatic("episodic_action", n_episodes=3)
    s = exploration_init(static, HYPER)
    for _ in range(3):
        s = _step(static, s)
    assert float(s.epsilon) == pytest.approx(0.99**3, rel=1e-6)
    s = _step(static, s, term=True, collided=True)  # reset to the (uncounted) episode's value
    assert float(s.epsilon) == pytest.approx(1.0) and int(s.collisions) == 1
    s = _step(static, s)
    factor = 0.99 + (0.999 - 0.99) * 1 / (1 + 5.0)
    assert float(s.epsilon) == pytest.approx(factor, rel=1e-6)
    assert float(action_decay_factor(HYPER, 5)) == pytest.approx(0.9945)
    assert float(action_decay_factor(HYPER, 1e9)) == pytest.approx(0.999, abs=1e-7)
    s = _step(static, s, term=True, success=True)  # counted: next linspace value, count reset
    assert float(s.epsilon) == pytest.approx(0.525) and int(s.collisions) == 0
    low = s.replace(epsilon=jnp.float32(0.0501))
    assert float(_step(static, low).epsilon) == pytest.approx(0.05)  # floored at eps_end


def test_reward_based_numbers():
    f = lambda r, p: float(reward_based_epsilon(HYPER, 0.8, r, p))
    assert f(0.0, -10.0) == pytest.approx(0.8)  # episode start: the episodic value
    assert f(-5.0, -10.0) == pytest.approx(0.4)  # halfway to the previous return
    assert f(-10.0, -10.0) == pytest.approx(0.05)  # equal: floored at eps_end
    assert f(-15.0, -10.0) == pytest.approx(0.4)  # worse than last time: more random
    assert f(-40.0, -10.0) == pytest.approx(1.0)  # clipped at 1
    assert f(-5.0, 50.0) == pytest.approx(0.8)  # positive previous return: fall back
    static = ExplorationStatic("reward", n_episodes=3, count_only_successes=False)
    s = exploration_init(static, HYPER)
    s = _step(static, s, reward=-4.0, trunc=True)  # prev_return -4, next episode base 0.525
    assert float(s.epsilon) == pytest.approx(0.525)
    s = _step(static, s, reward=-1.0)
    assert float(s.epsilon) == pytest.approx(0.525 * 0.75)


def test_adaptive_learning_rate_numbers():
    lo, hi = 3.125e-5, 3.125e-4
    assert float(adaptive_learning_rate(HYPER, 0, 0)) == pytest.approx(lo)
    assert float(adaptive_learning_rate(HYPER, 3, 1)) == pytest.approx(lo + (hi - lo) * 0.75)
    assert float(adaptive_learning_rate(HYPER, jnp.array([2, 1]), jnp.array([0, 1]))) == (
        pytest.approx(lo + (hi - lo) * 0.75)
    )
    static = ExplorationStatic("episodic_action", n_episodes=10)
    s = exploration_init(static, HYPER)
    s = _step(static, s, term=True, collided=True)  # c = 1
    s = _step(static, s, trunc=True)  # forgotten once: c = 0.9
    s = _step(static, s)  # not an episode end: nothing forgotten
    s = _step(static, s, term=True, success=True)  # c = 0.81, s = 1
    assert float(s.recent_collisions) == pytest.approx(0.81)
    assert float(s.recent_successes) == pytest.approx(1.0)
    want = lo + (hi - lo) * 0.81 / 1.81
    assert float(exploration_learning_rate(HYPER, s)) == pytest.approx(want, rel=1e-5)
    two = exploration_init(static, HYPER, (2,))
    two = two.replace(recent_collisions=jnp.array([0.81, 1.0]), recent_successes=jnp.ones(2))
    want = lo + (hi - lo) * 1.81 / 3.81  # streams share one learner: counts are summed
    assert float(exploration_learning_rate(HYPER, two)) == pytest.approx(want, rel=1e-5)


def test_hyper_is_vmappable():
    static = ExplorationStatic("episodic", n_episodes=3)
    hypers = ExplorationHyper(eps_start=jnp.array([1.0, 0.5]), eps_end=jnp.array([0.0, 0.1]))
    hypers = jax.tree.map(lambda x: jnp.broadcast_to(jnp.asarray(x, jnp.float32), (2,)), hypers)

    def run(h):
        s = exploration_init(static, h)
        s = exploration_step(static, h, s, -1.0, True, False, False, True)
        return s.epsilon

    np.testing.assert_allclose(jax.vmap(run)(hypers), [0.5, 0.3], rtol=1e-6)
