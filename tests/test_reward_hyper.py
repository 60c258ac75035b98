"""A user reward with traced weights of its own: its fields are the keys ``task.reward.<field>``,
overridden and swept like any traced key; the shared weights are then unknown keys."""

import jax
import jax.numpy as jnp
import pytest
from flax import struct

import homing_jax as hj
from homing_jax.errors import UserError
from homing_jax.launch import overrides
from homing_jax.rewards import RewardHyper, reward_hyper
from homing_jax.tasks.homing import make_homing


@struct.dataclass
class ProgressWeights:
    """Weights of the test reward.

    Attributes:
        progress_gain: reward per metre of progress towards the target.
        crash: reward of a collision.
    """

    progress_gain: float = 2.0
    crash: float = -5.0


@hj.register_reward("test_progress_weighted", hyper=ProgressWeights, replace=True)
def progress_weighted(x: hj.RewardInputs, w: ProgressWeights):
    progress = x.prev_target_distance_m - x.target_distance_m
    r = w.progress_gain * progress + jnp.where(x.collision, w.crash, 0.0)
    return r.astype(jnp.float32), {"progress": progress.astype(jnp.float32)}


def _inputs(**kw):
    z = jnp.float32(0.0)
    base = dict(
        pose=jnp.zeros(3), velocity=jnp.zeros(2), target_xy=jnp.zeros(2),
        target_distance_m=jnp.float32(1.0), prev_target_distance_m=jnp.float32(1.5),
        target_bearing_rad=z, in_sight=jnp.bool_(True), lidar=jnp.zeros(0),
        collision=jnp.bool_(False), reached=jnp.bool_(False), step=jnp.int32(0),
        action=jnp.int32(0),
    )  # fmt: skip
    return hj.RewardInputs(**{**base, **kw})


def test_the_task_carries_the_rewards_own_weights():
    assert reward_hyper("test_progress_weighted") is ProgressWeights
    assert reward_hyper("max_distance") is RewardHyper
    env = make_homing("room8", reward="test_progress_weighted")
    h = env.default_hyper()
    assert isinstance(h.reward, ProgressWeights) and h.reward.progress_gain == 2.0
    r, terms = env.reward_fn(_inputs(), h.reward)
    assert float(r) == pytest.approx(2.0 * 0.5) and float(terms["progress"]) == pytest.approx(0.5)
    r, _ = env.reward_fn(_inputs(collision=jnp.bool_(True)), h.reward.replace(crash=-7.0))
    assert float(r) == pytest.approx(1.0 - 7.0)
    assert env.inert_hyper() == {}  # it reads every field of its own weights


def test_its_fields_are_traced_keys_and_the_shared_weights_are_not():
    ov = {"obs": "state", "reward": "test_progress_weighted", "task.reward.progress_gain": 3.5}
    _, hyper, _, _ = overrides.resolve("dqn_homing", ov)
    assert float(hyper.task.reward.progress_gain) == 3.5 and float(hyper.task.reward.crash) == -5
    # vmappable like any traced leaf
    other = hyper.task.reward.replace(progress_gain=1.0)
    both = jax.tree.map(lambda a, b: jnp.stack([jnp.asarray(a), jnp.asarray(b)]),
                        hyper.task.reward, other)  # fmt: skip
    gains = jax.vmap(lambda w: progress_weighted(_inputs(), w)[0])(both)
    assert gains.tolist() == pytest.approx([3.5 * 0.5, 0.5])
    with pytest.raises((KeyError, UserError, ValueError), match="found"):
        overrides.resolve("dqn_homing", {**ov, "task.reward.found": 10.0})


def test_bad_weights_are_refused():
    with pytest.raises(UserError, match="flax.struct dataclass"):
        hj.register_reward("test_bad_hyper", hyper=dict)
    with pytest.raises(UserError, match="not fields of"):
        hj.register_reward("test_bad_reads", hyper=ProgressWeights, reads=("found",))

    @struct.dataclass
    class NoDefault:
        w: float

    with pytest.raises(UserError, match="needs a default"):
        hj.register_reward("test_no_default", hyper=NoDefault)
