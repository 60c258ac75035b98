"""Facing task (DSOM paper): reward, start angles, table vs MJX, hand-made scores, trainers."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from sensor_helpers import jit_quick

from homing_jax.engine.loop import as_arrays
from homing_jax.experiments.facing import build as T
from homing_jax.experiments.facing import protocol as E
from homing_jax.experiments.facing.cache import load_table
from homing_jax.experiments.facing.data import CACHE_DIR, collect_samples_table
from homing_jax.sim.robot import DriveHyper
from homing_jax.tasks import facing as F

PAPER2 = F.calibration("paper2")  # this file checks the facing_arena geometry and its zone
NOISE_FREE = F.FacingHyper(threshold=PAPER2.threshold, drive=DriveHyper())
# The table-based protocol compiled, not run op by op (the policy is a static argument)
evaluate = jit_quick(E.evaluate, static_argnums=1)
episode_from = jit_quick(E.episode_from, static_argnums=1)


@pytest.fixture(scope="module")
def table():
    return load_table(str(CACHE_DIR / "table_0.25deg.npz"))


@pytest.fixture(scope="module")
def task():
    return F.make_facing()


def test_reward_condition_numbers():
    facing = jnp.array([0.45, 0.9, 0.45])  # 0.315 + 0.9 + 0.315 = 1.53
    fig2 = jnp.array([0.42, 0.67, 0.33])  # the paper's Fig. 2: 1.195, not rewarded
    edge = jnp.array([0.5, 0.7, 0.5])  # exactly 1.4: the test is strict
    assert float(F.facing_score(facing)) == pytest.approx(1.53)
    assert float(F.facing_score(fig2)) == pytest.approx(1.195)
    assert float(F.reward_of(facing, jnp.int32(F.STOP), 1.4)) == 1.0
    assert float(F.reward_of(facing, jnp.int32(0), 1.4)) == 0.0  # only stopping pays
    assert float(F.reward_of(fig2, jnp.int32(F.STOP), 1.4)) == 0.0
    assert float(F.reward_of(edge + 1e-4, jnp.int32(F.STOP), 1.4)) == 1.0
    assert float(F.reward_of(edge - 1e-4, jnp.int32(F.STOP), 1.4)) == 0.0


def test_start_angles():
    a = F.start_angles_deg()
    assert a.shape == (42,) and np.sum(a == 0) == 2 and set(np.abs(a)) == set(F.PAPER_ANGLES_DEG)
    u = F.start_angles_deg(unique=True)
    assert u.shape == (40,) and len(set(u.tolist())) == 40 and 180 in u and -180 not in u


def test_table_geometry(table):
    assert table.retina.shape == (1440, 3)
    at0 = np.asarray(F.table_retina(table, jnp.float32(0.0)))
    assert at0[1] > 0.85 and abs(at0[0] - at0[2]) < 0.02  # facing: symmetric, centre full
    good = np.asarray(F.facing_score(table.retina)) > 1.4
    yaws = np.rad2deg(np.asarray(table.yaw0_rad) + np.arange(1440) * np.asarray(table.step_rad))
    assert good.any() and np.abs(yaws[good]).max() < 4.0  # a narrow window around facing
    assert float(np.asarray(F.table_retina(table, jnp.deg2rad(180.0))).sum()) == 0.0


def test_rule3_scores_deterministic_and_by_hand(table):
    key = jax.random.PRNGKey(0)
    policy = E.rule_policy(3, threshold=PAPER2.threshold)
    m1 = evaluate(key, policy, table, NOISE_FREE)
    m2 = evaluate(jax.random.PRNGKey(5), policy, table, NOISE_FREE)
    np.testing.assert_array_equal(np.asarray(m1["per_start"]), np.asarray(m2["per_start"]))
    # By hand, 34-degree turns and the default [-1.30, +1.53] degree window: 0 stops at once;
    # +-2 are outside it and bounce back and forth. At +-35 the stripes see no blue, so the
    # blind action (turn right) applies: +35 lands at +1 and stops; -35 turns away, comes round
    # to +19 and then bounces between +19 and -15. -90 turns right 7 times to +32, then once
    # more to -2: outside the window (it was won with the legacy 6.7-degree window).
    starts = F.start_angles_deg()
    won = set(starts[np.asarray(m1["per_start"]) > 0].tolist())
    assert won == {0.0, 35.0}
    assert float(m1["success"]) == pytest.approx(3 / 42)
    r, moves = episode_from(key, policy, table, NOISE_FREE, jnp.deg2rad(35.0))
    assert float(r) == 1.0 and int(moves) == 2


@pytest.fixture(scope="module")
def mjx_episodes(task):
    """Noise-free rule-5 episodes in MJX from two start yaws: yaws, obs, actions, rewards."""
    model = task.scene.mjx_model
    policy = E.rule_policy(5, slow_below=0.7, threshold=PAPER2.threshold)

    def episode(yaw0):
        state, ts = task.reset(jax.random.PRNGKey(0), NOISE_FREE, model)
        state = state.replace(data=F.posed_data(task, model, yaw0))
        obs0 = task.observe(None, model, state.data, None, None)

        def move(c, k):
            st, obs = c
            a = policy(obs)
            data, _ = task.move(k, model, st.data, a, NOISE_FREE)
            new_obs = task.observe(None, model, data, None, None)
            r = F.reward_of(new_obs, a, NOISE_FREE.threshold)
            return (st.replace(data=data), new_obs), (F.yaw_of(task, data), new_obs, a, r)

        _, out = jax.lax.scan(move, (state, obs0), jax.random.split(jax.random.PRNGKey(1), 12))
        return out

    starts = jnp.deg2rad(jnp.array([14.0, -12.0]))
    # lax.map, not vmap: the same episodes, and batching the solver's nested loops would
    # double the trace time
    run = jit_quick(lambda s: jax.lax.map(episode, s))
    return starts, jax.tree.map(np.asarray, run(starts))


def test_turns_calibrated(mjx_episodes):
    starts, (yaws, _, actions, _) = mjx_episodes
    prev = np.concatenate([np.asarray(starts)[:, None], yaws[:, :-1]], axis=1)
    turned = np.rad2deg(np.angle(np.exp(1j * (yaws - prev))))
    nominal = np.asarray(F.ACTION_ANGLES_DEG)[actions]
    assert {0, 1, 3, 4} <= set(actions.ravel().tolist())  # every turn is measured
    np.testing.assert_allclose(turned, nominal, atol=0.5)


def test_table_matches_mjx(table, mjx_episodes):
    starts, (yaws, obs, actions, rewards) = mjx_episodes
    from_table = np.asarray(jax.vmap(jax.vmap(lambda y: F.table_retina(table, y)))(yaws))
    np.testing.assert_allclose(from_table, obs, atol=0.03)
    policy = E.rule_policy(5, slow_below=0.7, threshold=PAPER2.threshold)
    for i, y0 in enumerate(np.asarray(starts)):
        r, moves = episode_from(jax.random.PRNGKey(0), policy, table, NOISE_FREE, y0)
        first = np.flatnonzero(rewards[i] > 0)
        assert float(r) == float(first.size > 0)
        if first.size:
            assert int(moves) == first[0] + 1


TINY = dict(n_iterations=40, eval_every=20, n_units=16, topology="small_world", nb_link=1)
DEV = dict(scenario="dev", eps_l=0.1, eps_l_after=0.01, n_b=20.0)


@pytest.fixture(scope="module")
def tiny_trainers():
    # 200 table samples of seed 0 (paper2's facing_arena sets):
    # collect_samples_table(PRNGKey(0), table, task_hyper("paper2"), 200)
    fixed = dict(
        regime="fixed", samples="table", n_samples=200, sample_seed=0, calibration="paper2"
    )
    return {
        "fixed": T.build_facing(**fixed, **TINY),
        "online": T.build_facing(regime="online", sim="table", **TINY),
    }


def test_fixed_trainer_uses_the_table_samples(tiny_trainers, table):
    ref = collect_samples_table(jax.random.PRNGKey(0), table, F.task_hyper("paper2"), 200)
    data = tiny_trainers["fixed"].dataset.data
    order = np.argsort(np.asarray(ref.action), kind="stable")  # the trainer sorts by action
    np.testing.assert_allclose(
        np.asarray(data.obs).reshape(-1, 3), np.asarray(ref.obs)[order], atol=1e-6
    )


@pytest.mark.parametrize("regime", ["fixed", "online"])
def test_trainer_chunk_shapes_and_seeds(tiny_trainers, regime):
    tr = tiny_trainers[regime]
    hyper = as_arrays(T.facing_hyper(tr, **DEV))
    keys = jax.random.split(jax.random.PRNGKey(3), 2)
    carry = jit_quick(jax.vmap(tr.init, (0, None)))(keys, hyper)
    run_chunk = jit_quick(jax.vmap(tr.run_chunk, (0, None)))  # one compile for both chunks
    carry, m = run_chunk(carry, hyper)
    expected = {"eval/success", "eval/reward_per_move", "eval/success_unique", "iteration",
                "td_abs", "train/reward", "num_allowed"}  # fmt: skip
    assert expected <= set(m)
    for k, v in m.items():
        assert v.shape == (2, 1), k
        assert np.all(np.isfinite(np.asarray(v, np.float64))), k
    assert np.all(np.asarray(m["iteration"]) == 20)
    w = np.asarray(tr.learner_state(carry).dsom.weights)
    assert not np.allclose(w[0], w[1])  # vmapped seeds differ
    carry, m = run_chunk(carry, hyper)
    assert run_chunk._cache_size() == 1
    assert np.all(np.asarray(m["num_allowed"]) == 5)  # grown at n_b = 20


def test_scan_unroll_keeps_the_updates(tiny_trainers):
    """Unrolling the chunk's scan (for GPUs) trains the same learner: same weights and Q."""
    base = tiny_trainers["fixed"]
    tr4 = T.build_facing(
        regime="fixed",
        samples="table",
        n_samples=200,
        sample_seed=0,
        scan_unroll=2,
        calibration="paper2",
        **TINY,
    )
    assert tr4.static == dataclasses.replace(base.static, scan_unroll=2)
    hyper = as_arrays(T.facing_hyper(base, **DEV))
    out = []
    for tr in (base, tr4):
        carry = tr.init(jax.random.PRNGKey(5), hyper)
        carry, m = jit_quick(tr.run_chunk)(carry, hyper)
        out.append((tr.learner_state(carry), m))
    (s1, m1), (s4, m4) = out
    # the field reaches the chunk's scan (else the equality below would hold trivially)
    carry = tr4.init(jax.random.PRNGKey(5), hyper)
    eqns = jax.make_jaxpr(tr4.run_chunk)(carry, hyper).jaxpr.eqns
    assert [e.params["unroll"] for e in eqns if e.primitive.name == "scan"][0] == 2
    for a, b in zip(jax.tree.leaves(s1), jax.tree.leaves(s4), strict=True):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(m1["td_abs"], m4["td_abs"], rtol=1e-5)
    with pytest.raises(ValueError, match="scan_unroll"):
        T.build_facing(regime="fixed", samples="table", n_samples=200, scan_unroll=0, **TINY)


def test_online_mjx_trainer_traces():
    """The MJX online regime (GPU runs) builds and has the same metric shapes (trace only)."""
    tr = T.build_facing(regime="online", sim="mjx", n_iterations=4, eval_every=2)
    hyper = as_arrays(T.facing_hyper(tr))
    carry = jax.eval_shape(tr.init, jax.random.PRNGKey(0), hyper)
    _, m = jax.eval_shape(tr.run_chunk, carry, hyper)
    assert m["eval/success"].shape == (1,) and m["td_abs"].shape == (1,)
