"""DQN homing trainer: chunk shapes, learning in room8 (state obs), counted episodes, transfer."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from sensor_helpers import jit_quick

from homing_jax.engine import metrics as tm
from homing_jax.engine.loop import as_arrays
from homing_jax.experiments.homing.build import build_dqn_homing
from homing_jax.learners import exploration as ex
from homing_jax.learners.dqn import params_to_bytes

# One static config for every compiled test (the mjx step scan costs most of the compile).
STATIC = dict(
    scene="room8",
    obs="state",
    reward="simple",
    # fresh starts after a collision (the report restarts from the collided start: training
    # success then rises more slowly, 0.02 -> 0.15 over these 4 chunks, seed 0, 2 CPU cores)
    collision_reset="new",
    network_kwargs={"hidden_sizes": (64, 64)},
    n_envs=16,
    steps_per_chunk=200,
    n_chunks=4,
    replay_size=20_000,
    batch_size=64,
    learning_starts=1000,
    strategy="episodic",
    n_episodes=300,
    count_only_successes=False,
)
KEYS = (
    "env_steps", "updates", "episodes", "successes", "counted_episodes", "training_done",
    "episodes_chunk", "success_rate", "collision_rate", "timeout_rate", "episode_return",
    "episode_length", "loss", "q_mean", "td_abs_mean", "epsilon", "lr",
)  # fmt: skip


def _hyper(trainer):
    h = trainer.default_hyper()
    h = h.replace(
        learner=h.learner.replace(gamma=0.975, target_period=200),
        exploration=h.exploration.replace(eps_start=1.0, eps_end=0.05),
    )
    return as_arrays(h)


@pytest.fixture(scope="module")
def run():
    """Four chunks of the tiny run (about 12 s after a ~25 s compile on 2 cores)."""
    tr = build_dqn_homing(**STATIC)
    hyper = _hyper(tr)
    # 800 moves of 16 robots run here: optimised, but at backend level 1, which compiles
    # about 15 % faster than the default and runs as fast (the same metrics)
    chunk = jax.jit(tr.run_chunk, compiler_options={"xla_backend_optimization_level": 1})
    carry = jit_quick(tr.init)(jax.random.PRNGKey(0), hyper)  # runs once: a cheap compile
    out = []
    for _ in range(STATIC["n_chunks"]):
        carry, m = chunk(carry, hyper)
        out.append(jax.tree.map(np.asarray, m))
    return tr, carry, out


def test_chunk_metrics_shapes_and_finite(run):
    _, _, out = run
    m = out[0]
    assert set(KEYS) <= set(m)
    assert any(k.startswith("reward/") for k in m)
    for k, v in m.items():
        assert v.shape == (1,), k
        assert np.all(np.isfinite(v)), k
    assert m["env_steps"][0] == STATIC["n_envs"] * STATIC["steps_per_chunk"]
    assert out[-1]["updates"][0] > 0 and out[-1]["lr"][0] > 0


def test_learns_room8_state(run):
    _, _, out = run
    sr = [float(m["success_rate"][0]) for m in out]
    # measured (seed 0, 2 CPU cores, conftest's XLA flags): 0.04, 0.16, 0.45, 0.27 (0.04, 0.14,
    # 0.58, 0.23 with XLA's default fusion emitters) -- assert a wide margin
    assert max(sr[2:]) > sr[0] + 0.25, sr


def test_count_only_successful_episodes(run):
    env = run[0].task
    for only, expect in ((True, 1), (False, 3)):
        static = ex.ExplorationStatic(strategy="episodic", n_episodes=10, count_only_successes=only)
        flat = {"strategy": "episodic", "n_episodes": 10, "count_only_successes": only}
        tr = build_dqn_homing(env=env, **{**STATIC, **flat, "n_envs": 4})
        assert tr.static.exploration == static
        hyper = tr.default_hyper()
        carry = _FakeCarry(ex.exploration_init(static, hyper.exploration, (4,)), jnp.int32(0))
        ts = _FakeTs(
            reward=jnp.zeros(4),
            terminated=jnp.array([True, True, False, False]),
            truncated=jnp.array([False, False, True, False]),
            first=jnp.zeros(4, bool),
            metrics={"success": jnp.array([1.0, 0, 0, 0]), "collision": jnp.array([0, 1.0, 0, 0])},
        )
        explore, counted = tm.schedule_step(tr.static.exploration, hyper.exploration, carry, ts)
        assert int(counted) == expect
        eps = ex.linear_episode_epsilon(1.0, 0.05, expect, 10)
        np.testing.assert_allclose(explore.epsilon[:3], eps, rtol=1e-6)


class _FakeCarry:
    def __init__(self, explore, counted):
        self.explore, self.counted = explore, counted


class _FakeTs:
    def __init__(self, **kw):
        self.__dict__.update(kw)


def test_transfer_loads_params_exactly_and_vmapped_seeds_differ(run):
    tr, carry, _ = run
    saved = params_to_bytes(carry.learner.params)
    tr2 = build_dqn_homing(init_params=saved, env=tr.task, **STATIC)
    hyper = _hyper(tr2)
    loaded = jit_quick(tr2.init_learner)(jax.random.PRNGKey(7), hyper)  # what tr2.init uses
    leaves = zip(jax.tree.leaves(carry.learner.params), jax.tree.leaves(loaded.params), strict=True)
    for a, b in leaves:
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    np.testing.assert_array_equal(  # the target network starts as the loaded one
        jax.tree.leaves(loaded.target_params)[-1], jax.tree.leaves(carry.learner.params)[-1]
    )
    keys = jax.random.split(jax.random.PRNGKey(1), 2)
    fresh = jit_quick(jax.vmap(tr.init_learner, (0, None)))(keys, hyper)
    w = [x for x in jax.tree.leaves(fresh.params) if x.ndim == 3][0]  # a [seed, in, out] kernel
    assert not np.allclose(w[0], w[1])


def test_reset_calls_leave_exploration_unchanged(run):
    static = ex.ExplorationStatic(strategy="episodic_action", n_episodes=10)
    flat = {"strategy": "episodic_action", "n_episodes": 10, "count_only_successes": True}
    tr = build_dqn_homing(env=run[0].task, **{**STATIC, **flat, "n_envs": 2})
    assert tr.static.exploration == static
    hyper = tr.default_hyper()
    explore = ex.exploration_init(static, hyper.exploration, (2,)).replace(
        epsilon=jnp.array([0.5, 0.5], jnp.float32)
    )
    no = jnp.zeros(2, bool)
    ts = _FakeTs(
        reward=jnp.array([0.0, -1.0]),
        terminated=no,
        truncated=no,
        first=jnp.array([True, False]),  # stream 0: a next_step reset call, no action taken
        metrics={"success": jnp.zeros(2), "collision": jnp.zeros(2)},
    )
    carry = _FakeCarry(explore, jnp.int32(0))
    new, counted = tm.schedule_step(tr.static.exploration, hyper.exploration, carry, ts)
    assert int(counted) == 0
    assert float(new.epsilon[0]) == 0.5 and float(new.episode_return[0]) == 0.0
    assert float(new.epsilon[1]) < 0.5 and float(new.episode_return[1]) == -1.0


def test_replay_slots_follow_the_next_step_autoreset(run):
    """Every slot after a done one is the reset call's (autoreset, never sampled) and the slot
    after that starts the next episode; truncations need no side ring."""
    tr, carry, _ = run
    assert tr.task.static.autoreset == "next_step" and tr.replay_static.final_capacity == 0
    rb = jax.tree.map(np.asarray, carry.replay)
    cap, count = tr.replay_static.capacity, int(rb.count)
    order = (int(rb.ptr) - count + np.arange(count)) % cap  # written slots, oldest first
    done = (rb.terminated | rb.truncated)[order]
    auto, start = rb.autoreset[order], rb.start[order]
    assert auto.any() and rb.truncated.any()
    np.testing.assert_array_equal(auto[1:], done[:-1])
    np.testing.assert_array_equal(start[1:], auto[:-1])
    assert not (auto & done).any() and (rb.reward[order][auto] == 0).all()


def test_nstep_chunk_runs_with_finite_loss(run):
    """n_step=3 wired through: the replay ring gets it, one short chunk learns (finite loss)."""
    small = dict(n_envs=4, steps_per_chunk=40, n_chunks=1, replay_size=400, batch_size=16,
                 learning_starts=48, n_step=3)  # fmt: skip
    tr = build_dqn_homing(env=run[0].task, **{**STATIC, **small})
    assert tr.replay_static.n_step == 3
    hyper = _hyper(tr)
    carry = jit_quick(tr.init)(jax.random.PRNGKey(0), hyper)
    carry, m = jit_quick(tr.run_chunk)(carry, hyper)
    assert float(m["updates"][0]) > 0
    for k in ("loss", "q_mean", "td_abs_mean"):
        assert np.isfinite(m[k][0]) and (k != "loss" or m[k][0] > 0), k
    with pytest.raises(ValueError, match="n_step must be an integer >= 1"):
        build_dqn_homing(env=run[0].task, n_step=0)
