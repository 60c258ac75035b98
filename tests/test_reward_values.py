"""Every library reward, valued by hand: poses placed by hand, the expected reward and terms
written out (report, Section 2.1.4 / Table 3.1, default weights), plus the ``reads`` each reward
declares checked against what its code reads (the inert-key rule rests on them)."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from homing_jax.rewards import RewardHyper, RewardInputs, get_reward, reward_reads

H = RewardHyper()  # found 100, collision -100, step -1, 5 m, pi, 0.5, 0.5, -0.75


def placed(robot=(0.0, 0.0, 0.0), target=(2.0, 0.0), *, in_sight=False, lidar=(),
           collision=False, reached=False) -> RewardInputs:  # fmt: skip
    """Inputs of a robot at ``robot`` = (x, y, yaw) and a target at ``target`` (metres)."""
    x, y, yaw = robot
    dx, dy = target[0] - x, target[1] - y
    bearing = math.atan2(dy, dx) - yaw
    bearing = math.atan2(math.sin(bearing), math.cos(bearing))
    f = jnp.float32
    return RewardInputs(
        pose=jnp.array(robot, f), velocity=jnp.zeros(2, f), target_xy=jnp.array(target, f),
        target_distance_m=f(math.hypot(dx, dy)), prev_target_distance_m=f(3.0),
        target_bearing_rad=f(bearing), in_sight=jnp.bool_(in_sight),
        lidar=jnp.array(lidar, f), collision=jnp.bool_(collision), reached=jnp.bool_(reached),
        step=jnp.int32(3), action=jnp.int32(0),
    )  # fmt: skip


def value(name, x, h=H):
    reward, terms = get_reward(name)(x, h)
    return float(reward), {k: float(v) for k, v in terms.items()}


# (reward, inputs, expected reward, expected terms)
CASES = [
    # simple: -1 a move, +100 found (found beats a collision in the same move), -100 collision
    ("simple", placed(), -1.0, {"terminal": 0.0, "step": -1.0}),
    ("simple", placed(reached=True), 100.0, {"terminal": 100.0, "step": 0.0}),
    ("simple", placed(collision=True), -100.0, {"terminal": -100.0, "step": 0.0}),
    ("simple", placed(reached=True, collision=True), 100.0, {"terminal": 100.0, "step": 0.0}),
    # dynamic: -(0.5 d / 5 + 0.5 |bearing| / pi); target 2 m dead ahead: -(0.2 + 0) = -0.2
    ("dynamic", placed(), -0.2, {"terminal": 0.0, "dynamic": -0.2}),
    # robot facing +y, target 2.5 m to its right (bearing -pi/2): -(0.25 + 0.25) = -0.5
    ("dynamic", placed((0, 0, math.pi / 2), (2.5, 0)), -0.5, {"terminal": 0.0, "dynamic": -0.5}),
    # 6 m behind: both terms clipped to 1: -1
    ("dynamic", placed((0, 0, 0), (-6, 0)), -1.0, {"terminal": 0.0, "dynamic": -1.0}),
    ("dynamic", placed(collision=True), -100.0, {"terminal": -100.0, "dynamic": 0.0}),
    # in_sight: the dynamic value while seen (2 m at bearing 0.5 rad: -(0.2 + 0.25/pi)), else -1
    (
        "in_sight",
        placed(target=(2 * math.cos(0.5), 2 * math.sin(0.5)), in_sight=True),
        -(0.2 + 0.25 / math.pi),
        {"terminal": 0.0, "in_sight": -(0.2 + 0.25 / math.pi), "blind": 0.0},
    ),  # fmt: skip
    ("in_sight", placed(), -1.0, {"terminal": 0.0, "in_sight": 0.0, "blind": -1.0}),
    # max_distance: seen: 0.5 x dynamic (2 m ahead: -0.1); unseen with the front beam the
    # longest: -0.75; unseen otherwise (or with no lidar): -1
    (
        "max_distance",
        placed(in_sight=True, lidar=(1.0, 3.0)),
        -0.1,
        {"terminal": 0.0, "in_sight": -0.1, "free_ahead": 0.0, "other": 0.0},
    ),
    (
        "max_distance",
        placed(lidar=(3.0, 1.0, 2.9)),
        -0.75,
        {"terminal": 0.0, "in_sight": 0.0, "free_ahead": -0.75, "other": 0.0},
    ),
    (
        "max_distance",
        placed(lidar=(1.0, 3.0, 2.0)),
        -1.0,
        {"terminal": 0.0, "in_sight": 0.0, "free_ahead": 0.0, "other": -1.0},
    ),
    (
        "max_distance",
        placed(),
        -1.0,
        {"terminal": 0.0, "in_sight": 0.0, "free_ahead": 0.0, "other": -1.0},
    ),
    (
        "max_distance",
        placed(reached=True, in_sight=True),
        100.0,
        {"terminal": 100.0, "in_sight": 0.0, "free_ahead": 0.0, "other": 0.0},
    ),
]


@pytest.mark.parametrize("name, x, reward, terms", CASES)
def test_library_reward_values(name, x, reward, terms):
    got_reward, got_terms = value(name, x)
    assert got_reward == pytest.approx(reward, abs=1e-6)
    assert got_terms == pytest.approx(terms, abs=1e-6)


def _fields_read(name: str) -> set[str]:
    # the hyper fields the reward's traced program uses (any input of an equation or output)
    fields = list(RewardHyper.__dataclass_fields__)
    x = placed(lidar=(1.0, 2.0))
    jaxpr = jax.make_jaxpr(lambda *v: get_reward(name)(x, RewardHyper(*v)))(*jax.tree.leaves(H))
    jaxpr = jaxpr.jaxpr
    used = {id(v) for e in jaxpr.eqns for v in e.invars} | {id(v) for v in jaxpr.outvars}
    return {f for f, var in zip(fields, jaxpr.invars, strict=True) if id(var) in used}


@pytest.mark.parametrize("name", ["simple", "dynamic", "in_sight", "max_distance"])
def test_declared_reads_are_what_the_code_reads(name):
    reads, lidar_reads = reward_reads(name)
    assert set(reads) == _fields_read(name)
    for field in lidar_reads:  # acts with a lidar, not without one
        bumped = H.replace(**{field: getattr(H, field) - 1.0})
        x_lidar, x_none = placed(lidar=(3.0, 1.0)), placed()
        assert value(name, x_lidar, bumped)[0] != value(name, x_lidar)[0]
        assert value(name, x_none, bumped) == value(name, x_none)


def test_every_library_reward_has_hand_computed_cases():
    assert {c[0] for c in CASES} == {"simple", "dynamic", "in_sight", "max_distance"}
    assert np.isclose(H.max_angle_rad, math.pi)
