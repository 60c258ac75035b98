"""Retina: hue ratios of vertical stripes on synthetic images with known answers, and in the
DSOM arena (blue diamond on red walls)."""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from homing_jax.sensors.camera import CameraStatic, make_camera, render
from homing_jax.sensors.retina import (
    RetinaStatic,
    hue_mask,
    retina,
    rgb_to_hsv,
    stripe_weights,
)
from homing_jax.sim.scene import load_scene

RED, BLUE, GREY = (0.85, 0.1, 0.1), (0.1, 0.15, 0.9), (0.5, 0.5, 0.5)


def synthetic():
    """16 x 32 red image; blue in columns 6..9 (rows 0..7), 14..17 (all) and 24..25 (rows 0..3)."""
    img = np.tile(np.array(RED, np.float32), (16, 32, 1))
    img[:8, 6:10] = BLUE
    img[:, 14:18] = BLUE
    img[:4, 24:26] = BLUE
    img[12:, 0:2] = GREY  # grey has no hue: never counted
    return jnp.asarray(img)


def test_known_ratios_columns():
    st = RetinaStatic(positions=(7.5, 15.5, 24.5), width=4.0, units="column")
    np.testing.assert_allclose(np.asarray(retina(synthetic(), st)), [0.5, 1.0, 0.125], atol=1e-6)


def test_known_ratios_fraction_default():
    st = RetinaStatic(positions=(0.25, 0.5, 0.75), width=0.125)  # 4-column stripes
    w = stripe_weights(st, 32)
    np.testing.assert_array_equal(np.nonzero(w[1])[0], [14, 15, 16, 17])
    np.testing.assert_allclose(np.asarray(retina(synthetic(), st)), [0.5, 1.0, 0.125], atol=1e-6)


def test_angles_and_narrow_stripes():
    st = RetinaStatic(positions=(0.0,), width=1e-3, units="deg", hfov_deg=90.0)
    w = stripe_weights(st, 32)
    assert w.sum() == 1.0 and np.nonzero(w[0])[0].tolist() == [16]  # narrow: nearest column
    left = RetinaStatic(positions=(20.0, -20.0), width=5.0, units="deg", hfov_deg=90.0)
    cols = [np.nonzero(r)[0] for r in stripe_weights(left, 32)]
    assert cols[0].max() < 16 <= cols[1].min()  # positive angles are on the left


def test_hue_and_bands():
    px = jnp.array([[[0, 0, 1.0], [1.0, 0, 0], [0, 1.0, 0], [0.9, 0, 0.1], [0.5, 0.5, 0.5]]])
    h, s, v = map(np.asarray, rgb_to_hsv(px))
    np.testing.assert_allclose(h[0, :4], [240, 0, 120, 353.333], atol=1e-3)
    assert s[0, 4] == 0.0 and v[0, 0] == 1.0
    red = RetinaStatic(hue_deg=(340.0, 20.0))  # wraps through 0
    np.testing.assert_array_equal(np.asarray(hue_mask(px, red))[0], [0, 1, 0, 1, 0])
    np.testing.assert_array_equal(np.asarray(hue_mask(px, RetinaStatic()))[0], [1, 0, 0, 0, 0])
    with pytest.raises(ValueError):
        RetinaStatic(units="mm")


def test_retina_in_facing_arena():
    sc = load_scene("facing_arena")
    cam = make_camera(sc, CameraStatic(width=32, height=24))
    st = RetinaStatic()
    frames = []
    for yaw in (0.0, np.pi):  # diamond ahead on the east wall / behind
        d = mujoco.MjData(sc.mj_model)
        d.qpos[3:7] = [np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)]
        mujoco.mj_forward(sc.mj_model, d)
        frames.append(mjx.put_data(sc.mj_model, d))
    data = jax.tree.map(lambda *x: jnp.stack(x), *frames)
    fn = jax.jit(jax.vmap(lambda d: retina(render(cam, sc.mjx_model, d).rgb, st)))
    r = np.asarray(fn(data))
    assert r.shape == (2, 3) and ((0 <= r) & (r <= 1)).all()
    assert r[0, 1] > 0.1 and r[0, 1] >= r[0, 0] and r[0, 1] >= r[0, 2]
    assert (r[1] == 0).all()
