"""A user reward's output is checked when traced, with messages that name the reward."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import pytest

from homing_jax.errors import UserError
from homing_jax.rewards import checked_reward, register_reward
from homing_jax.rewards.library import RewardHyper
from homing_jax.rewards.registry import _REWARDS


def _inputs():
    z = jnp.zeros((), jnp.float32)
    from homing_jax.rewards.inputs import RewardInputs

    return RewardInputs(
        pose=jnp.zeros(3), velocity=jnp.zeros(2), target_xy=jnp.zeros(2),
        target_distance_m=z, prev_target_distance_m=z, target_bearing_rad=z,
        in_sight=jnp.bool_(False), lidar=jnp.zeros(4), collision=jnp.bool_(False),
        reached=jnp.bool_(False), step=jnp.int32(0), action=jnp.int32(0),
    )  # fmt: skip


BAD = {
    "python_float": (
        lambda x, h: (1.0, {}),
        "reward 'test_bad_python_float' returned a reward that is a Python float; expected a "
        "float scalar array of shape () (one robot: use jnp operations, e.g. jnp.float32(1.0) "
        "or jnp.where(...), not Python floats)",
    ),
    "shape": (
        lambda x, h: (x.lidar, {}),
        "reward 'test_bad_shape' returned a reward that is an array of shape (4,) and dtype "
        "float32; expected a float scalar array of shape ()",
    ),
    "no_terms": (
        lambda x, h: x.target_distance_m,
        "reward 'test_bad_no_terms' returned an array of shape () and dtype float32; expected "
        "(reward, terms): a float32 scalar array and a dict of float32 scalar arrays",
    ),
    "terms_list": (
        lambda x, h: (x.target_distance_m, [x.target_distance_m]),
        "reward 'test_bad_terms_list' returned terms that are a Python list; expected",
    ),
    "term_shape": (
        lambda x, h: (x.target_distance_m, {"near": x.pose}),
        "reward 'test_bad_term_shape': term 'near' is an array of shape (3,) and dtype float32",
    ),
    "int_reward": (
        lambda x, h: (x.action, {}),
        "reward 'test_bad_int_reward' returned a reward that is an array of shape () and dtype "
        "int32; expected a float scalar array",
    ),
    "concrete": (
        lambda x, h: (jnp.float32(1.0 if x.reached else 0.0), {}),
        "reward 'test_bad_concrete' turns a traced value into a Python value",
    ),
}


@pytest.fixture(scope="module", autouse=True)
def _registered():
    for name, (fn, _) in BAD.items():
        register_reward(f"test_bad_{name}", overwrite=True)(fn)
    register_reward("test_good", overwrite=True)(
        lambda x, h: (-x.target_distance_m, {"dist": -x.target_distance_m})
    )
    yield
    for name in [*(f"test_bad_{n}" for n in BAD), "test_good"]:
        _REWARDS.pop(name, None)


@pytest.mark.parametrize("name", list(BAD))
def test_bad_reward_is_named_at_trace_time(name):
    fn = checked_reward(f"test_bad_{name}")
    with pytest.raises(UserError) as e:
        jax.eval_shape(fn, _inputs(), RewardHyper())  # tracing only: no compile
    assert str(e.value).startswith(BAD[name][1])


def test_good_reward_passes_and_runs_jitted():
    fn = checked_reward("test_good")
    reward, terms = jax.jit(fn)(_inputs(), RewardHyper())
    assert float(reward) == 0.0 and set(terms) == {"dist"}


def test_library_rewards_pass_the_check():
    from homing_jax.rewards import list_rewards, reward_hyper

    for name in list_rewards():
        if not name.startswith("test_"):  # each with its own weights (RewardHyper or declared)
            weights = reward_hyper(name)()
            reward, terms = jax.eval_shape(checked_reward(name), _inputs(), weights)
            assert reward.shape == () and all(t.shape == () for t in terms.values())
