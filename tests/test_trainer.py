"""The generic trainer: pairs nobody wrote a trainer for, registries, eval and resume of sweeps.

* DQN on the facing table (retina, MLP) learns through ``build_facing(learner="dqn")``;
* DQN on a corridor task defined only here, registered with ``register_task``, finds the
  known optimum through ``make_trainer``;
* DSOM-Q on the facing task's fixed samples through the same trainer;
* duplicate names in every registry are refused unless ``replace=True``;
* ``homing_jax.evaluate`` (``homing-jax eval``) on a facing and a DQN sweep, values checked;
* a resumed DQN sweep, bit-identical with the replay checkpointed, refilled without it.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from flax import struct
from sensor_helpers import jit_quick

import homing_jax as hj
from homing_jax.engine.loop import as_arrays
from homing_jax.engine.trainer import TrainStatic, make_trainer
from homing_jax.experiments.facing.build import build_facing, facing_hyper
from homing_jax.launch import overrides, presets, sweep
from homing_jax.launch.runs import learner_of_run
from homing_jax.learners import exploration as ex
from homing_jax.registry import (
    LEARNERS,
    TASKS,
    make_learner,
    make_task,
    register_learner,
    register_task,
)
from homing_jax.tasks import homing
from homing_jax.tasks.core import Timestep
from homing_jax.types import ObsSpec

# -- (a) DQN x facing table ------------------------------------------------------------------


@pytest.fixture(scope="module")
def dqn_facing_run():
    """12 chunks of 1000 moves of 4 robots (about 8 s compile + 2 s run on 2 cores)."""
    tr = build_facing(
        regime="online", learner="dqn", network="mlp", network_kwargs={"hidden_sizes": (32, 32)},
        n_envs=4, n_episodes=600, n_iterations=12_000, eval_every=1000, batch_size=32,
        learning_starts=128, replay_size=4000, calibration="paper2",
    )  # fmt: skip
    h = facing_hyper(tr)
    hyper = as_arrays(h.replace(learner=h.learner.replace(gamma=0.9, target_period=100, lr=1e-3)))
    carry = jit_quick(tr.init)(jax.random.PRNGKey(0), hyper)  # one-off programs: quick compiles
    untrained = jit_quick(tr.evaluate)(carry.learner, hyper, jax.random.PRNGKey(1))
    chunk = jax.jit(tr.run_chunk)
    out = []
    for _ in range(tr.n_chunks):
        carry, m = chunk(carry, hyper)
        out.append(jax.tree.map(np.asarray, m))
    return tr, untrained, out


def test_dqn_learns_the_facing_table(dqn_facing_run):
    tr, untrained, out = dqn_facing_run
    assert tr.learner.update_mode == "replay" and tr.replay_static is not None
    assert tr.learner.static.obs_shape == (3,) and tr.learner.static.network == "mlp"
    for m in out:
        assert all(v.shape == (1,) and np.isfinite(v).all() for v in m.values())
    ev = np.array([float(m["eval/success"][0]) for m in out])
    # measured (seed 0, 2 CPU cores): untrained 0.0; last six chunks 0.31 0.45 0.52 0.33 0.50
    # 0.52 (the paper's 42 starts, 2 % turn noise)
    base = float(untrained["success"])
    assert base <= 0.1, base
    assert ev[-6:].mean() > base + 0.2 and ev[-6:].max() > base + 0.3, ev
    assert out[-1]["updates"][0] > 0 and out[-1]["epsilon"][0] == pytest.approx(0.05)
    assert out[-1]["episodes"][0] > 1000


# -- (b) DQN x a corridor defined here -------------------------------------------------------

CORRIDOR_LEN = 5  # cells 0..4; the robot starts in cell 0, +1 for entering cell 4
CORRIDOR_MOVES = 12  # moves before truncation


@struct.dataclass
class CorridorHyper:
    step_reward: float = 0.0  # reward of every move that does not reach the end


@struct.dataclass
class CorridorState:
    pos: jax.Array  # int32 cell
    step: jax.Array  # int32 moves in the episode


@dataclasses.dataclass(frozen=True)
class CorridorStatic:
    length: int = CORRIDOR_LEN
    max_steps: int = CORRIDOR_MOVES
    autoreset: str = "same_step"


class Corridor:
    """A 1-D corridor: one-hot position, actions 0 left / 1 right, terminated at the right end,
    truncated after ``max_steps`` moves, reset in the same call (``same_step``)."""

    num_actions = 2
    capabilities = frozenset({"evaluate"})  # the task contract: its own test protocol
    success_metric = "success"

    def __init__(self, static: CorridorStatic = CorridorStatic()):
        self.static = static
        self.obs_spec = ObsSpec(shape=(static.length,), dtype=jnp.float32)

    def default_hyper(self) -> CorridorHyper:
        return CorridorHyper()

    def _obs(self, pos):
        return jax.nn.one_hot(pos, self.static.length, dtype=jnp.float32)

    @staticmethod
    def _metrics(success, done, n):
        f = jnp.float32
        return {"success": success.astype(f), "episode_length": jnp.where(done, n, 0).astype(f)}

    def reset(self, key, hyper, model=None):
        del key, hyper, model
        state = CorridorState(jnp.int32(0), jnp.int32(0))
        no = jnp.bool_(False)
        obs = self._obs(state.pos)
        metrics = self._metrics(no, no, 0)
        return state, Timestep(obs, jnp.float32(0.0), no, no, jnp.bool_(True), obs, metrics)

    def step(self, key, state, action, hyper, model=None):
        del key, model
        pos = jnp.clip(state.pos + 2 * action - 1, 0, self.static.length - 1).astype(jnp.int32)
        n = state.step + 1
        terminated = pos == self.static.length - 1
        truncated = (n >= self.static.max_steps) & ~terminated
        done = terminated | truncated
        reward = jnp.where(terminated, 1.0, hyper.step_reward).astype(jnp.float32)
        reached = self._obs(pos)
        new = CorridorState(jnp.where(done, 0, pos), jnp.where(done, 0, n))
        obs = jnp.where(done, self._obs(0), reached)
        ts = Timestep(obs, reward, terminated, truncated, done, reached,
                      self._metrics(terminated, done, n))  # fmt: skip
        return new, ts

    def evaluate(self, key, policy, hyper, model):
        """Greedy episodes from cell 0: ``success_rate`` and ``mean_steps`` (moves to the end
        or the move limit)."""
        n = 2
        state, ts = jax.vmap(self.reset, (0, None, None))(jax.random.split(key, n), hyper, model)

        def body(c, k):
            state, obs, first, pstate, alive, success, steps = c
            action, pstate = policy.act(pstate, obs, first)
            state, ts = jax.vmap(self.step, (0, 0, 0, None, None))(
                jax.random.split(k, n), state, action, hyper, model
            )
            success = success | (alive & ts.terminated)
            steps = steps + alive.astype(jnp.int32)
            alive = alive & ~(ts.terminated | ts.truncated)
            return (state, ts.obs, ts.first, pstate, alive, success, steps), None

        init = (state, ts.obs, ts.first, policy.init(ts.obs), jnp.ones(n, bool),
                jnp.zeros(n, bool), jnp.zeros(n, jnp.int32))  # fmt: skip
        final, _ = jax.lax.scan(body, init, jax.random.split(key, self.static.max_steps))
        return {"success_rate": jnp.mean(final[5]), "mean_steps": jnp.mean(final[6])}


CORRIDOR_TASK = "test_corridor_1d"


@pytest.fixture(scope="module")
def corridor_name():
    register_task(CORRIDOR_TASK, lambda **kw: Corridor(CorridorStatic(**kw)), replace=True)
    return CORRIDOR_TASK


def test_dqn_solves_a_task_defined_in_the_test(corridor_name):
    task = make_task(corridor_name)
    assert corridor_name in TASKS and isinstance(task, Corridor)
    learner = make_learner("dqn", task.obs_spec, task.num_actions, network="mlp",
                           network_kwargs={"hidden_sizes": (16,)})  # fmt: skip
    static = TrainStatic(
        n_envs=4, steps_per_chunk=200, n_chunks=3, replay_size=2000, batch_size=32,
        learning_starts=64, exploration=ex.ExplorationStatic("episodic", 60, False),
        eval_episodes=2,
    )  # fmt: skip
    tr = make_trainer(task, learner, static)
    h = tr.default_hyper()
    hyper = as_arrays(h.replace(learner=h.learner.replace(gamma=0.9, target_period=50, lr=3e-3)))
    carry = jit_quick(tr.init)(jax.random.PRNGKey(0), hyper)
    before = jit_quick(tr.evaluate)(carry.learner, hyper, jax.random.PRNGKey(1))
    chunk = jit_quick(tr.run_chunk)
    for _ in range(static.n_chunks):
        carry, m = chunk(carry, hyper)
    after = {
        k: float(v) for k, v in tr.evaluate(carry.learner, hyper, jax.random.PRNGKey(1)).items()
    }
    # the known answer: always right, the end reached in length - 1 = 4 moves
    assert after == {"success_rate": 1.0, "mean_steps": CORRIDOR_LEN - 1.0}, (before, after)
    assert float(m["env_steps"][0]) == 4 * 200 * 3 and float(m["updates"][0]) > 0
    q = tr.learner.greedy(carry.learner, jnp.eye(CORRIDOR_LEN)[: CORRIDOR_LEN - 1])
    np.testing.assert_array_equal(np.asarray(q), 1)  # right in every cell before the end
    assert float(m["success_rate"][0]) > 0.5  # epsilon-greedy training episodes succeed too


# -- (c) DSOM-Q x facing, fixed samples ------------------------------------------------------


def test_dsom_q_fixed_facing_chunk_shapes_and_seeds():
    tr = build_facing(regime="fixed", samples="table", n_samples=200, n_iterations=40,
                      eval_every=20, n_units=16)  # fmt: skip
    assert tr.static.data == "dataset" and tr.learner.update_mode == "online"
    hyper = as_arrays(facing_hyper(tr, scenario="dev", eps_l=0.1, eps_l_after=0.01, n_b=20.0))
    keys = jax.random.split(jax.random.PRNGKey(3), 2)
    carry = jit_quick(jax.vmap(tr.init, (0, None)))(keys, hyper)
    chunk = jit_quick(jax.vmap(tr.run_chunk, (0, None)))
    carry, m = chunk(carry, hyper)
    assert {"eval/success", "eval/reward_per_move", "iteration", "updates", "td_abs"} <= set(m)
    assert all(v.shape == (2, 1) and np.isfinite(np.asarray(v)).all() for v in m.values())
    assert np.all(np.asarray(m["iteration"]) == 20) and np.all(np.asarray(m["updates"]) == 20)
    succ = np.asarray(m["eval/success"])
    assert np.all((succ >= 0) & (succ <= 1))
    w = np.asarray(carry.learner.dsom.weights)
    assert w.shape == (2, 16, 3) and not np.allclose(w[0], w[1])  # the two seeds differ
    carry, m = chunk(carry, hyper)
    assert np.all(np.asarray(m["num_allowed"]) == 5)  # grown at n_b = 20


# -- (d) registries --------------------------------------------------------------------------


def test_duplicate_names_are_refused_unless_replaced(corridor_name):
    def factory(**kw):
        return Corridor(CorridorStatic(**kw))

    for name in (corridor_name, "homing"):  # a user's entry and a built-in
        with pytest.raises(ValueError, match="already registered"):
            register_task(name, factory)
    register_task(corridor_name, factory, replace=True)
    assert TASKS.get(corridor_name) is factory

    def build(obs_spec, num_actions, **static):
        return make_learner("dqn", obs_spec, num_actions, network="mlp", **static)

    with pytest.raises(ValueError, match="already registered"):
        register_learner("dqn", build)
    register_learner("test_mlp_dqn", build, replace=True)
    with pytest.raises(ValueError, match="already registered"):
        register_learner("test_mlp_dqn", build)
    assert LEARNERS.get("test_mlp_dqn") is build

    def preset(**kw):
        return build_facing(**kw), {}

    with pytest.raises(ValueError, match="already registered"):
        presets.register_preset("facing", preset)
    presets.register_preset("test_facing_preset", preset, replace=True)
    with pytest.raises(ValueError, match="already registered"):
        presets.register_preset("test_facing_preset", preset)
    presets.register_preset("test_facing_preset", preset, replace=True)
    assert presets.get_preset("test_facing_preset").fn is preset

    mode = homing.OBSERVATIONS.get("state")
    with pytest.raises(ValueError, match="already registered"):
        homing.register_observation("state", mode.sense, mode.spec)
    homing.register_observation("test_state_copy", mode.sense, mode.spec, replace=True)
    with pytest.raises(ValueError, match="already registered"):
        homing.register_observation("test_state_copy", mode.sense, mode.spec)
    new = homing.register_observation("test_state_copy", mode.sense, mode.spec, replace=True)
    assert homing.OBSERVATIONS.get("test_state_copy") is new
    assert homing.HomingStatic(obs="test_state_copy").obs == "test_state_copy"


# -- (e) eval of a facing and a DQN sweep ----------------------------------------------------

FACING_SPEC = {
    "name": "facing-tiny", "preset": "facing", "seeds": 2,
    "overrides": {"regime": "fixed", "samples": "table", "n_samples": 200, "n_iterations": 40,
                  "eval_every": 20, "n_units": 16, "calibration": "legacy_noise_free"},
}  # fmt: skip
DQN_SPEC = {
    "name": "dqn-facing-tiny", "preset": "dqn_facing", "seeds": 2,
    "overrides": {"n_envs": 2, "n_episodes": 40, "n_iterations": 240, "eval_every": 60,
                  "batch_size": 16, "learning_starts": 32, "replay_size": 400},
}  # fmt: skip


def test_eval_of_a_facing_sweep(tmp_path):
    res = sweep.run_sweep(FACING_SPEC, tmp_path / "f", quiet=True)
    assert res.complete
    rows = hj.evaluate(tmp_path / "f")
    assert len(rows) == 1 and len(rows[0]["per_seed"]) == 2
    per_seed = [r["success"] for r in rows[0]["per_seed"]]
    # a noise-free protocol: the test of the saved learner is the sweep's last in-chunk one
    final = res.metrics[0]["eval/success"][:, -1]
    np.testing.assert_array_equal(np.asarray(per_seed, np.float32), final)
    assert all(0.0 <= s <= 1.0 for s in per_seed)
    assert rows[0]["success"] == pytest.approx(np.mean(per_seed))
    # and it is trainer.evaluate recomputed on the saved learner, with any key
    tr, state, (c, s) = learner_of_run(tmp_path / "f", config=0, seed=1)
    hyper = as_arrays(overrides.resolve("facing", FACING_SPEC["overrides"])[1])
    again = jit_quick(tr.evaluate)(state, hyper, jax.random.PRNGKey(123))
    assert (c, s) == (0, 1) and float(again["success"]) == per_seed[1]


def test_eval_of_a_dqn_sweep(tmp_path):
    res = sweep.run_sweep(DQN_SPEC, tmp_path / "d", quiet=True)
    assert res.complete and res.metrics[0]["eval/success"].shape == (2, 4)
    rows = hj.evaluate(tmp_path / "d")
    trainer, hyper, _, _ = overrides.resolve("dqn_facing", DQN_SPEC["overrides"])
    hyper = as_arrays(hyper)
    evaluate = jit_quick(trainer.evaluate)
    for s, row in enumerate(rows[0]["per_seed"]):
        tr, state, _ = learner_of_run(tmp_path / "d", config=0, seed=s)
        key = jax.random.fold_in(jax.random.PRNGKey(1), s)  # evaluate_sweep's key of run (0, s)
        again = {k: float(v) for k, v in evaluate(state, hyper, key).items()}
        assert 0.0 <= row["success"] <= 1.0
        for k in ("success", "success_unique", "reward_per_move"):
            assert row[k] == pytest.approx(again[k], abs=1e-6), (s, k)


# -- (f) resume of a DQN sweep ---------------------------------------------------------------


def _metrics(res):
    return {k: np.asarray(v).copy() for k, v in res.metrics[0].items()}


def test_resumed_dqn_sweep(tmp_path, capsys):
    with_replay = {**DQN_SPEC, "replay_checkpoint_every": 1}
    full = _metrics(sweep.run_sweep(with_replay, tmp_path / "full", quiet=True))
    part = sweep.run_sweep(with_replay, tmp_path / "cut", quiet=True, max_chunks=2)
    assert not part.complete
    done = sweep.run_sweep(with_replay, tmp_path / "cut", quiet=True, resume=True)
    assert done.complete
    resumed = _metrics(done)
    assert resumed.keys() == full.keys()
    for k in full:  # the replay was saved at the resumed chunk: bit for bit
        np.testing.assert_array_equal(resumed[k], full[k], err_msg=k)

    # default: the replay is not saved; a resume refills it and goes on
    sweep.run_sweep(DQN_SPEC, tmp_path / "cut0", quiet=True, max_chunks=2)
    capsys.readouterr()
    done0 = sweep.run_sweep(DQN_SPEC, tmp_path / "cut0", quiet=False, resume=True)
    assert "restarts empty" in capsys.readouterr().out
    assert done0.complete
    m0 = _metrics(done0)
    assert m0["eval/success"].shape == full["eval/success"].shape == (2, 4)
    assert all(np.isfinite(v).all() for v in m0.values())
    # the first two chunks are the same runs; later ones see a refilled replay
    np.testing.assert_array_equal(m0["eval/success"][:, :2], full["eval/success"][:, :2])
    np.testing.assert_array_equal(m0["env_steps"], full["env_steps"])
