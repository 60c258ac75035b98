"""Loop carries batched from the start (``sim/carry.py``) and the one-loop turn-then-settle drive.

``batched_like`` must change no value (a float's signed zero, NaN, integers, booleans, PRNG
keys) and must make a vmapped ``lax.scan`` batch its body once where an unbatched carry leaf
made it batch twice. ``drive(..., settle_substeps=k)`` runs the command, then ``k`` steps of
zero command in one loop: the same motion as two ``drive`` calls (up to float rounding, which
the contacts amplify to ~1e-5 m) and the collision flag of either part.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from mujoco import mjx

from homing_jax.sim.carry import batched_like
from homing_jax.sim.robot import DriveHyper, DriveStatic, drive, pose, set_pose


def test_values_are_unchanged_bit_for_bit():
    tree = {
        "f": jnp.array([-0.0, 0.0, jnp.nan, -jnp.inf, 1.5], jnp.float32),
        "i": jnp.array([-3, 0, 7], jnp.int32),
        "u8": jnp.array([0, 255], jnp.uint8),
        "b": jnp.array([True, False]),
        "key": jax.random.key(3),
    }
    out = jax.jit(batched_like)(tree, jnp.float32(jnp.nan))  # even a NaN reference adds 0
    f = np.asarray(out["f"])
    assert np.array_equal(np.signbit(f), np.signbit(np.asarray(tree["f"])))
    np.testing.assert_array_equal(f, np.asarray(tree["f"]))  # NaN where NaN
    for k in ("i", "u8", "b"):
        assert out[k].dtype == tree[k].dtype
        np.testing.assert_array_equal(np.asarray(out[k]), np.asarray(tree[k]))
    assert jnp.array_equal(jax.random.key_data(out["key"]), jax.random.key_data(tree["key"]))


def _batch_passes(tie: bool) -> int:
    from jax._src.interpreters import batching

    calls = [0]
    real = batching.batch_jaxpr

    def counting(*a, **k):
        calls[0] += 1
        return real(*a, **k)

    def run(x):
        init = (x, jnp.int32(0))  # the counter enters unbatched, leaves batched
        init = batched_like(init, x) if tie else init

        def body(c, _):
            x, n = c
            return (x * 0.5, n + (x > 0.1).astype(jnp.int32)), None

        return jax.lax.scan(body, init, None, length=3)[0]

    batching.batch_jaxpr = counting
    try:
        jax.make_jaxpr(jax.vmap(run))(jnp.arange(4.0))
    finally:
        batching.batch_jaxpr = real
    return calls[0]


def test_a_tied_carry_is_batched_in_one_pass():
    pytest.importorskip("jax._src.interpreters.batching")
    assert _batch_passes(tie=False) == 2  # the fixed point: a second pass of the body
    assert _batch_passes(tie=True) == 1


def test_turn_then_settle_in_one_loop_moves_as_two_drives(room8):
    m, info = room8.mjx_model, room8.info
    turn, settle = DriveStatic(substeps=25), 10

    def start(yaw):
        d = set_pose(mjx.make_data(m), info, 0.0, 0.0, yaw, jnp.float32(0.0))
        return mjx.kinematics(m, d)

    def one(key, yaw, v, w):
        d, hit = drive(key, m, start(yaw), v, w, info, turn, DriveHyper(), settle_substeps=settle)
        return pose(d, info), d.qvel, hit

    def two(key, yaw, v, w):
        d, h1 = drive(key, m, start(yaw), v, w, info, turn, DriveHyper())
        d, h2 = drive(key, m, d, 0.0, 0.0, info, DriveStatic(substeps=settle), DriveHyper())
        return pose(d, info), d.qvel, h1 | h2

    keys = jax.random.split(jax.random.PRNGKey(0), 3)
    args = (keys, jnp.array([0.0, 1.0, -2.0]), jnp.array([0.0, 0.2, 0.0]),
            jnp.array([0.6, 0.0, -0.6]))  # fmt: skip
    both = jax.jit(lambda *a: (jax.vmap(one)(*a), jax.vmap(two)(*a)))
    (p1, v1, h1), (p2, v2, h2) = jax.tree.map(np.asarray, both(*args))
    np.testing.assert_allclose(p1, p2, atol=1e-4)
    np.testing.assert_allclose(v1, v2, atol=1e-3)
    np.testing.assert_array_equal(h1, h2)
    # the settle stopped the robot: at rest after the zero command, moved by the command
    # (1 s of 0.6 rad/s or 0.2 m/s, less the wheel servos' start-up lag)
    assert np.abs(v1).max() < 0.05
    assert 0.4 < p1[0, 2] < 0.65 and 0.05 < p1[1, 0] < 0.21 and -2.65 < p1[2, 2] < -2.4
