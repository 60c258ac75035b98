"""The report's reward systems (001, Section 2.1.4 and Table 3.1), registered by name.

All share :class:`RewardHyper`; terminal values (+100 found, -100 collision) are hyper too.
Every system returns its terms so they can be logged as ``reward/<term>``; ``reward`` is the
terminal reward on a terminal transition and the shaping reward otherwise, as in the report.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from homing_jax.rewards.inputs import RewardHyper, RewardInputs
from homing_jax.rewards.registry import register_reward

Array = jax.Array


def terminal(x: RewardInputs, h: RewardHyper) -> tuple[Array, Array]:
    """(is_terminal, terminal reward): found beats collision when both happen in one move."""
    r = jnp.where(x.reached, h.found, jnp.where(x.collision, h.collision, 0.0))
    return x.reached | x.collision, r


def dynamic_shaping(x: RewardInputs, h: RewardHyper) -> Array:
    """Distance and angle to the target mapped linearly to [-1, 0] (0 at the target, facing)."""
    d = jnp.clip(x.target_distance_m / h.max_distance_m, 0.0, 1.0)
    a = jnp.clip(jnp.abs(x.target_bearing_rad) / h.max_angle_rad, 0.0, 1.0)
    return -(h.distance_weight * d + (1.0 - h.distance_weight) * a)


def _combine(x, h, shaping, terms):
    is_term, r_term = terminal(x, h)
    reward = jnp.where(is_term, r_term, shaping)
    terms = {"terminal": r_term, **{k: jnp.where(is_term, 0.0, v) for k, v in terms.items()}}
    return reward.astype(jnp.float32), {k: v.astype(jnp.float32) for k, v in terms.items()}


@register_reward("simple", reads=("found", "collision", "step"))
def simple(x: RewardInputs, h: RewardHyper):
    """-1 per move (``h.step``); +100 found, -100 collision."""
    s = jnp.asarray(h.step, jnp.float32) + 0.0 * x.target_distance_m
    return _combine(x, h, s, {"step": s})


_DYNAMIC = ("max_distance_m", "max_angle_rad", "distance_weight")


@register_reward("dynamic", reads=("found", "collision", *_DYNAMIC))
def dynamic(x: RewardInputs, h: RewardHyper):
    """Distance and angle to the target mapped to [-1, 0], whether or not it is seen."""
    s = dynamic_shaping(x, h)
    return _combine(x, h, s, {"dynamic": s})


@register_reward("in_sight", reads=("found", "collision", "step", *_DYNAMIC))
def in_sight(x: RewardInputs, h: RewardHyper):
    """The dynamic reward while the target is in view, else ``h.step`` (-1)."""
    dyn = dynamic_shaping(x, h)
    s = jnp.where(x.in_sight, dyn, h.step)
    return _combine(
        x,
        h,
        s,
        {"in_sight": jnp.where(x.in_sight, dyn, 0.0), "blind": jnp.where(x.in_sight, 0.0, h.step)},
    )


def front_is_longest(lidar: Array) -> Array:
    """True when beam 0 (straight ahead) is at least as long as every other beam."""
    if lidar.shape[-1] == 0:
        return jnp.array(False)
    return lidar[0] >= jnp.max(lidar)


@register_reward(
    "max_distance",
    reads=("found", "collision", "step", *_DYNAMIC, "in_sight_scale", "free_ahead"),
    lidar_reads=("free_ahead",),
)
def max_distance(x: RewardInputs, h: RewardHyper):
    """Report's final system: in sight -0.5..0 (dynamic, scaled); free space ahead -0.75;
    other -1; +100 found; -100 collision."""
    dyn = h.in_sight_scale * dynamic_shaping(x, h)
    free = front_is_longest(x.lidar)
    s = jnp.where(x.in_sight, dyn, jnp.where(free, h.free_ahead, h.step))
    terms = {
        "in_sight": jnp.where(x.in_sight, dyn, 0.0),
        "free_ahead": jnp.where(~x.in_sight & free, h.free_ahead, 0.0),
        "other": jnp.where(~x.in_sight & ~free, h.step, 0.0),
    }
    return _combine(x, h, s, terms)
