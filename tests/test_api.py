"""The public Python API: make, train, sweep, results, custom rewards."""

from __future__ import annotations

import subprocess
import sys

import jax.numpy as jnp
import numpy as np
import pytest
from test_sweep import ToyStatic, ToyTrainer, register_toy

import homing_jax as hj
from homing_jax.rewards import registry


@pytest.fixture(autouse=True)
def _toy():
    register_toy()


def test_public_names_and_light_import():
    for name in hj.__all__:
        assert getattr(hj, name) is not None, name
    assert hj.register_reward is registry.register_reward
    code = "import homing_jax, sys; assert 'jax' not in sys.modules, 'heavy import'"
    subprocess.run([sys.executable, "-c", code], check=True)


def test_sweep_returns_results(tmp_path):
    spec = {"preset": "toy", "seeds": 2, "axes": {"grid": {"lr": [0.1, 0.5]}}}
    res = hj.sweep(spec, tmp_path / "s", quiet=True)
    assert [r["lr"] for r in res.summary] == [0.1, 0.5]
    assert res.metrics[1]["eval/score"].shape == (2, 6)
    try:
        import pandas  # noqa: F401
    except ImportError:
        with pytest.raises(ImportError, match="pandas"):
            res.to_dataframe()
    else:
        assert len(res.to_dataframe()) == 2
    again = hj.SweepResults(tmp_path / "s")
    assert again.summary == res.summary


def test_custom_reward_from_user_code_changes_training(tmp_path):
    @hj.register_reward("test_arm0_bonus", overwrite=True)
    def arm0_bonus(x: hj.RewardInputs, hyper):
        bonus = jnp.where(x.action == 0, 2.0, 0.0)
        return bonus, {"bonus": bonus}

    assert hj.get_reward("test_arm0_bonus") is arm0_bonus
    base = hj.train("toy", seeds=2, out=tmp_path / "a", quiet=True)
    bonus = hj.train("toy", seeds=2, out=tmp_path / "b", quiet=True, reward="test_arm0_bonus")
    # The bonus makes arm 0 (mean 0) the greedy choice: the bandit score collapses to 0.
    assert bonus.summary[0]["level"] < base.summary[0]["level"]
    assert not np.array_equal(bonus.metrics[0]["train/q_max"], base.metrics[0]["train/q_max"])


def test_train_a_trainer_object(tmp_path):
    res = hj.train(ToyTrainer(ToyStatic(n_arms=2)), seeds=1, out=tmp_path / "o", quiet=True,
                   lr=0.3)  # fmt: skip
    assert res.configs[0]["hyper"]["lr"] == pytest.approx(0.3)
    with pytest.raises(KeyError, match="unknown override key 'n_arms'"):
        hj.train(ToyTrainer(ToyStatic()), out=tmp_path / "p", quiet=True, n_arms=3)


def test_make_builds_tasks_and_lists_known():
    env = hj.make("homing", scene="room8", obs="state", reward="simple")
    assert env.num_actions > 0
    with pytest.raises(KeyError, match="known: facing, facing_table, homing"):
        hj.make("flying")


def test_custom_reward_reaches_the_homing_trainer():
    presets = pytest.importorskip("homing_jax.launch.presets")
    if "dqn_homing" not in presets.list_presets():
        pytest.skip("dqn_homing preset not available")

    @hj.register_reward("test_homing_reward", overwrite=True)
    def r(x: hj.RewardInputs, hyper):
        return -x.target_distance_m, {"dist": -x.target_distance_m}

    # Wiring only (no compile): the static override selects the user's function by name.
    resolve = pytest.importorskip("homing_jax.launch.overrides").resolve
    trainer, _, static, _ = resolve("dqn_homing", {"reward": "test_homing_reward"})
    assert static == {"reward": "test_homing_reward"}
    assert trainer.task.static.reward == "test_homing_reward"
