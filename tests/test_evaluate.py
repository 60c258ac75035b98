"""Homing evaluation (tasks/homing_eval.py): SPL formula, grid shortest paths on a toy grid,
metrics of constructed episodes, greedy episodes of an EvalPolicy."""

import numpy as np
import pytest
from sensor_helpers import jit_quick

from homing_jax.tasks.homing_eval import ShortestPaths, geodesic_distance, spl, summarize


def test_geodesic_distance_around_a_wall():
    # 5x5 grid, a wall in column 2 on rows 0..3: from (0, 0) to (0, 4) the path goes via row 4.
    blocked = np.zeros((5, 5), bool)
    blocked[0:4, 2] = True
    d = geodesic_distance(blocked, (0, 4), 1.0)
    # by hand: (0,0)-(1,1) diag, down to (3,1), (4,1) (no corner cut past the wall end (3,2)),
    # (4,2), (4,3), diag (3,4), up 3 to (0,4)
    expect = np.sqrt(2) + 2 + 1 + 1 + 1 + np.sqrt(2) + 3
    assert d[0, 0] == pytest.approx(expect)
    assert d[0, 4] == 0.0
    assert np.isinf(d[1, 2])  # blocked cells are unreachable
    # straight free line
    assert d[4, 4] == pytest.approx(4.0)


def test_spl_formula():
    s = np.array([True, True, False, True])
    lv = np.array([2.0, 4.0, 3.0, 0.0])
    pv = np.array([2.0, 8.0, 1.0, 0.0])
    # 1 (optimal), 0.5 (twice as long), 0 (failure), 1 (zero-length task)
    assert spl(s, lv, pv) == pytest.approx((1 + 0.5 + 0 + 1) / 4)
    # a path shorter than the estimate never scores above 1
    assert spl(np.array([True]), np.array([3.0]), np.array([2.5])) == pytest.approx(1.0)


def test_summarize_constructed_episodes():
    out = {
        "success": np.array([True, False, True, False]),
        "collision": np.array([False, True, False, False]),
        "steps": np.array([10, 5, 20, 60]),
        "path_m": np.array([3.0, 1.5, 12.0, 18.0]),
    }
    m = {k: float(v) for k, v in summarize(out, np.array([3.0, 1.5, 6.0, 0.5])).items()}
    assert m["success_rate"] == 0.5 and m["collision_rate"] == 0.25
    assert m["timeout_rate"] == 0.25
    assert m["mean_steps"] == pytest.approx(23.75)
    assert m["mean_steps_success"] == pytest.approx(15.0)
    assert m["spl"] == pytest.approx((1.0 + 0.5) / 4)


def test_shortest_paths_room10_partitions_lookup():
    from homing_jax.sim.scene import load_scene

    sp = ShortestPaths(load_scene("room10_partitions"))
    s = sp.sites
    host = np.array([sp.length(a, b, 0.5) for a in s for b in s])
    starts = np.repeat(s, len(s), axis=0)
    targets = np.tile(s, (len(s), 1))
    dev = np.asarray(sp.lengths_jax(starts, targets, 0.5))
    np.testing.assert_allclose(dev, host, rtol=1e-5, atol=1e-5)
    # partitions make some shortest paths longer than the straight line
    euclid = np.maximum(np.linalg.norm(starts - targets, axis=1) - 0.5, 0.0)
    assert np.all(host >= euclid - 0.08) and np.any(host > euclid + 1.0)


def test_evaluate_greedy_episodes_end_to_end(homing_env):
    import jax
    import jax.numpy as jnp

    from homing_jax.experiments.homing.build import build_dqn_homing
    from homing_jax.learners.dqn import DQNHyper
    from homing_jax.tasks.homing_eval import make_evaluator
    from homing_jax.types import EvalPolicy

    flat = {"obs": "state", "reward": "simple", "network": "mlp", "n_envs": 2}
    tr = build_dqn_homing(env=homing_env, replay_size=100, **flat)
    hyper = tr.default_hyper()
    learner = tr.learner.init(jax.random.PRNGKey(0), DQNHyper())

    def by_hand(ls):  # the greedy network on a one-frame stack, no frame memory
        def act(pstate, obs, first):
            del first
            return tr.learner.greedy(ls, obs[..., None]), pstate

        return EvalPolicy(init=lambda obs: None, act=act)

    # the trainer's policy picks the same actions (its stack restarts where first)
    obs = jax.random.normal(jax.random.PRNGKey(1), (6, 5))
    first = jnp.ones((6,), bool)
    mine, trainers = by_hand(learner), tr.policy(learner, hyper)
    a_hand, _ = mine.act(mine.init(obs), obs, first)
    a_tr, stack = trainers.act(trainers.init(obs), obs, first)
    np.testing.assert_array_equal(np.asarray(a_hand), np.asarray(a_tr))
    assert stack.shape == (6, 5, 1)

    evaluator = make_evaluator(homing_env, 4)
    # the policy holds functions: closed over; the learner state is an argument
    fn = jit_quick(lambda k, ls, h: evaluator(k, by_hand(ls), h))
    m = {k: float(v) for k, v in fn(jax.random.PRNGKey(0), learner, hyper.task).items()}
    assert m["episodes"] == 4
    assert m["success_rate"] + m["collision_rate"] + m["timeout_rate"] == pytest.approx(1.0)
    assert 1 <= m["mean_steps"] <= homing_env.static.max_steps
    assert 0.0 <= m["spl"] <= m["success_rate"] + 1e-6
    assert m["mean_shortest_m"] > 0
