"""Target pixels by colour (the report's marking): green distractors marked, a red wall not,
the target still; the identity mask only as the PRIVILEGED option."""

import jax
import mujoco
import numpy as np
import pytest
from mujoco import mjx
from sensor_helpers import posed_data, quick_jit

from homing_jax.sensors.camera import CameraStatic, make_camera, render, render_grey_u8
from homing_jax.sensors.target_colour import chromaticity, colour_match
from homing_jax.sim.scene import load_scene
from homing_jax.tasks.homing import HomingStatic, HomingTask

# robot poses in the house: facing the green chair (box), the green ball (sphere: the per-pixel
# fallback of the column caster), the target, and an inner wall painted red below
POSES = [(-1.0, 0.0, -1.2925), (4.0, -2.0, -0.7854), (2.5, -2.5, 0.0), (-4.0, 1.5, 0.0)]


def _gid(m, name):
    return mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, name)


@pytest.fixture(scope="module")
def house():
    sc = load_scene("house")
    m = sc.mj_model.__copy__()
    red = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_MATERIAL, "wall_red")
    m.geom_matid[_gid(m, "wall_in_0")] = red
    return sc, m, mjx.put_model(m), posed_data(sc, POSES)


def test_colour_match_numbers():
    refs = chromaticity(np.array([[0.1, 0.85, 0.1]], np.float32))
    rgb = np.array(
        [[0.1, 0.85, 0.1], [0.04, 0.34, 0.04], [0.15, 0.8, 0.15], [0.85, 0.1, 0.1],
         [0.01, 0.1, 0.01], [0.3, 0.6, 0.3]], np.float32,
    )  # fmt: skip
    got = np.asarray(colour_match(rgb, refs, 0.1, 0.2))
    # shaded target (chroma unchanged), distractor green (chroma 0.082 off), red, too dark, pale
    np.testing.assert_array_equal(got, [True, True, True, False, False, False])
    assert not np.asarray(colour_match(rgb[2:3], refs, 0.08, 0.2))[0]  # tolerance acts


@pytest.mark.parametrize("fast", [True, False])
def test_house_distractor_marked_red_wall_not(house, fast):
    sc, m, mx, data = house
    st = CameraStatic(width=32, height=24, fast=fast)
    cam = make_camera(sc, st)
    priv = make_camera(sc, CameraStatic(width=32, height=24, fast=fast,
                                        target_mark="identity_privileged"))  # fmt: skip

    def both(d):
        return render(cam, mx, d), render(priv, mx, d), render_grey_u8(cam, mx, d)

    img, pimg, (grey, mask) = jax.tree.map(np.asarray, quick_jit(jax.vmap(both), data)(data))
    chair, ball, wall = _gid(m, "green_chair"), _gid(m, "green_ball"), _gid(m, "wall_in_0")
    tgt = np.isin(img.seg, sc.info.target_geoms)
    for e, g in ((0, chair), (1, ball)):  # distractors in view: marked by colour, not by identity
        seen = img.seg[e] == g
        assert seen.sum() >= 6, seen.sum()
        assert img.target[e][seen].all() and not pimg.target[e][seen].any()
    assert tgt[2].sum() >= 20 and img.target[2][tgt[2]].all()  # the target is still marked
    red = img.seg[3] == wall
    assert red.sum() >= 100 and not img.target[3][red].any()
    # nothing but green things is marked; the PRIVILEGED mask is exactly the target's geoms
    green = np.isin(img.seg, [*sc.info.target_geoms, chair, ball, _gid(m, "plant_0"),
                              _gid(m, "plant_1")])  # fmt: skip
    assert not img.target[~green].any()
    np.testing.assert_array_equal(pimg.target, tgt)
    # the packed uint8 path marks the same pixels (255) as render()
    assert (mask != img.target).mean() <= 1e-3
    assert (grey[img.target & mask] == 255).all() and (grey[~mask] < 255).all()


def test_homing_modes_mark_by_colour_or_privileged_identity():
    sc = load_scene("house")
    for obs, mark in (("camera_lidar", "colour"),
                      ("camera_lidar_idmask_privileged", "identity_privileged")):  # fmt: skip
        env = HomingTask(sc, HomingStatic(scene="house", obs=obs, image_px=8))
        assert env.camera.static.target_mark == mark
    with pytest.raises(ValueError, match="target_mark"):
        CameraStatic(target_mark="identity")
