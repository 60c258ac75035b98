"""Camera: known geometry, fast (column) path == exact per-pixel path, DQN frame encoding."""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from sensor_helpers import posed_data, quick_jit

from homing_jax.sensors._grid_shading import cast_grid_coded, cast_grid_lit
from homing_jax.sensors.camera import (
    CameraStatic,
    _render,
    make_camera,
    pixel_slopes,
    render,
    render_grey_u8,
)
from homing_jax.sensors.lidar import LidarStatic
from homing_jax.sensors.observation import (
    DqnObsStatic,
    decode_frame,
    encode_frame,
    make_dqn_observer,
    observe,
    stack_push,
    stack_reset,
)
from homing_jax.sim.scene import load_scene

LIGHT = np.array([0.3, 0.2, -1.0]) / np.linalg.norm([0.3, 0.2, -1.0])


def facing(src, dst):
    return float(np.arctan2(dst[1] - src[1], dst[0] - src[0]))


@pytest.fixture(scope="module")
def room8_images():
    sc = load_scene("room8")
    st = CameraStatic(width=32, height=32)
    cam = make_camera(sc, st)
    spawn, target = sc.info.spawn_xy[0], sc.mj_model.body_pos[sc.info.target_body][:2]
    # the third robot stands in the east wall: its camera starts inside a box (exits, no NaN)
    poses = [(0.0, 0.0, 0.0), (*spawn, facing(spawn, target)), (3.98, 0.0, 0.3)]
    data = posed_data(sc, poses)
    fn = quick_jit(jax.vmap(lambda d: render(cam, sc.mjx_model, d)), data)
    img = jax.tree.map(np.asarray, fn(data))
    return sc, st, data, img


def test_wall_ahead_depth_is_analytic(room8_images):
    sc, st, data, img = room8_images
    cam_x = float(data.site_xpos[0, sc.info.camera_site, 0])
    east = mujoco.mj_name2id(sc.mj_model, mujoco.mjtObj.mjOBJ_GEOM, "wall_east")
    wall = img.seg[0] == east
    assert wall[
        st.height // 2 - 1 : st.height // 2 + 1, st.width // 2 - 1 : st.width // 2 + 1
    ].all()
    # z-depth of a wall square to the optical axis is the same at every pixel
    np.testing.assert_allclose(img.depth[0][wall], 4.0 - cam_x, atol=1e-4)


def test_wall_colour_and_sky(room8_images):
    sc, st, _, img = room8_images
    east = mujoco.mj_name2id(sc.mj_model, mujoco.mjtObj.mjOBJ_GEOM, "wall_east")
    wall = img.seg[0] == east
    shade = st.ambient + st.diffuse * max(0.0, float(np.dot([1.0, 0, 0], LIGHT)))
    expect = sc.mj_model.mat_rgba[sc.mj_model.geom_matid[east], :3] * shade
    np.testing.assert_allclose(img.rgb[0][wall], np.broadcast_to(expect, (wall.sum(), 3)), 1e-5)
    sky = img.seg[0] == -1
    assert sky[0].all() and not sky[-1].any()  # sky above the 1 m walls, floor below
    np.testing.assert_allclose(img.rgb[0][sky], np.broadcast_to(st.sky_rgb, (sky.sum(), 3)))
    assert (img.depth[0][sky] == st.far_m).all()
    np.testing.assert_allclose(img.grey, img.rgb @ np.array([0.299, 0.587, 0.114]), atol=1e-6)


def test_target_centred_when_facing_it(room8_images):
    sc, st, _, img = room8_images
    mask = img.target[1]
    assert mask.sum() >= 2
    np.testing.assert_array_equal(mask, np.isin(img.seg[1], sc.info.target_geoms))
    cols = np.nonzero(mask)[1]
    assert abs(cols.mean() + 0.5 - st.width / 2) < 0.6  # centred to within a pixel
    rows = np.nonzero(mask)[0]
    assert rows.max() == st.height // 2 - 1  # 8 m away the box rises from just above the horizon


def test_outputs_finite_and_typed(room8_images):
    sc, st, _, img = room8_images
    for x in (img.depth, img.rgb, img.grey):
        assert x.dtype == np.float32 and np.isfinite(x).all()
    east = mujoco.mj_name2id(sc.mj_model, mujoco.mjtObj.mjOBJ_GEOM, "wall_east")
    assert (img.seg[2] == east).mean() > 0.5  # inside the wall: its inner faces everywhere
    assert (img.depth[2] >= st.near_m).all()
    assert img.seg.dtype == np.int32 and img.target.dtype == bool
    assert 0 <= img.rgb.min() and img.rgb.max() <= 1


@pytest.mark.parametrize("name", ["facing_arena", "room10_partitions", "house"])
def test_fast_path_equals_exact(name):
    sc = load_scene(name)
    rng = np.random.default_rng(1)
    spawns = sc.info.spawn_xy[rng.choice(len(sc.info.spawn_xy), 2)]
    data = posed_data(sc, [(x, y, rng.uniform(-np.pi, np.pi)) for x, y in spawns])
    kw = dict(width=24, height=17, depth="ray")
    fast = make_camera(sc, CameraStatic(fast=True, **kw))
    slow = make_camera(sc, CameraStatic(fast=False, **kw))
    both = jax.vmap(lambda d: (render(fast, sc.mjx_model, d), render(slow, sc.mjx_model, d)))
    a, b = jax.tree.map(np.asarray, quick_jit(both, data)(data))
    same = a.seg == b.seg
    assert same.mean() >= 0.995
    # a differing pixel must sit on a boundary between the two geoms it shows
    for e, r, c in zip(*np.nonzero(~same), strict=True):
        nb = b.seg[e, max(r - 1, 0) : r + 2, max(c - 1, 0) : c + 2]
        assert a.seg[e, r, c] in nb
    np.testing.assert_allclose(a.depth[same], b.depth[same], rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(a.rgb[same], b.rgb[same], atol=1e-4)


def _spawn_wall_target_poses(sc, seed: int, n: int, wall_x: float, goal_back_m: float):
    """``n`` random spawn poses, one inside the east wall (at ``x = wall_x``), and one facing
    the target from ``goal_back_m`` metres."""
    rng = np.random.default_rng(seed)
    spawns = sc.info.spawn_xy[rng.choice(len(sc.info.spawn_xy), n)]
    goal = sc.mj_model.body_pos[sc.info.target_body][:2]
    poses = [(x, y, rng.uniform(-np.pi, np.pi)) for x, y in spawns]
    return [*poses, (wall_x, 0.0, 0.3), (goal[0] - goal_back_m, goal[1], 0.0)]


@pytest.mark.parametrize("name", ["room10_partitions", "house"])
def test_coded_caster_renders_the_lit_image(name):
    # both shading casters of the fast camera give the same image; house adds the per-pixel
    # fallback geoms, the pose inside the east wall exits through a box side, and the last pose
    # looks down onto the target's cap from close by
    sc = load_scene(name)
    wall_x = 4.98 if name == "room10_partitions" else 3.98
    data = posed_data(sc, _spawn_wall_target_poses(sc, 3, 3, wall_x, 0.3))
    cam = make_camera(sc, CameraStatic(width=32, height=24, hfov_deg=120.0))
    both = jax.vmap(
        lambda d: (
            _render(cam, sc.mjx_model, d, cast_grid_lit),
            _render(cam, sc.mjx_model, d, cast_grid_coded),
        )
    )
    a, b = jax.tree.map(np.asarray, quick_jit(both, data)(data))
    same = a.seg == b.seg
    assert same.mean() >= 0.999, (~same).sum()
    np.testing.assert_allclose(b.depth[same], a.depth[same], rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(b.rgb[same], a.rgb[same], atol=1e-6)
    assert np.isfinite(b.depth).all() and np.isfinite(b.rgb).all()
    assert (b.seg >= 0).mean() > 0.5 and b.target.any()


@pytest.mark.parametrize("name", ["room8", "house"])
def test_packed_grey_equals_encoded_render(name):
    # the one-key reduction (cast_grid_payload) gives the bytes of encoding render()'s image;
    # house brings per-pixel fallback geoms (sphere, capsule), the room8 pose inside the east
    # wall exits through a box, and far_m=3 clips part of every image to sky
    sc = load_scene(name)
    poses = _spawn_wall_target_poses(sc, 2, 2, 3.98, 0.8)  # the last faces the target from 0.8 m
    data = posed_data(sc, poses)
    cams = [
        make_camera(sc, CameraStatic(width=24, height=17)),
        make_camera(sc, CameraStatic(width=24, height=17, depth="ray", far_m=3.0, ambient=0.6)),
    ]

    def both(d):
        out = []
        for cam in cams:
            img = render(cam, sc.mjx_model, d)
            for mark in (True, False):
                g = jnp.round((254.0 if mark else 255.0) * jnp.clip(img.grey, 0.0, 1.0))
                ref = jnp.where(img.target, 255.0, g) if mark else g
                out.append(
                    (ref.astype(jnp.uint8), img.target, *render_grey_u8(cam, sc.mjx_model, d, mark))
                )
        return out

    seen = 0
    for ref, tref, grey, tgt in quick_jit(jax.vmap(both), data)(data):
        ref, grey = np.asarray(ref), np.asarray(grey)
        assert grey.dtype == np.uint8 and grey.shape == (len(poses), 17, 24)
        assert (ref != grey).mean() <= 1e-3, (ref != grey).sum()
        np.testing.assert_array_equal(np.asarray(tgt), np.asarray(tref))
        seen += int(np.asarray(tref).sum())
    assert seen > 0  # the last robot faces the target


def test_ray_depth_definition():
    st = CameraStatic(width=4, height=2, hfov_deg=90.0)
    u, v = pixel_slopes(st)
    np.testing.assert_allclose(u, [0.75, 0.25, -0.25, -0.75])  # left positive
    np.testing.assert_allclose(v, [0.25, -0.25])  # up positive
    with pytest.raises(ValueError):
        CameraStatic(fast=True, level=False)


# --- DQN observation -------------------------------------------------------------------------


def test_frame_encoding():
    lidar = LidarStatic(n_beams=4, out_of_range=10.0, round_m=0.1)
    st = DqnObsStatic(camera=CameraStatic(width=4, height=3), lidar=lidar)
    grey = jnp.array([[0.0, 0.5, 1.0, 0.25]] * 3)
    target = jnp.zeros((3, 4), bool).at[1, 2].set(True)
    ranges = jnp.array([0.12, 3.5, 10.0, 2.04])
    f = np.asarray(encode_frame(grey, target, ranges, st))
    assert f.shape == (4, 4) and f.dtype == np.uint8
    assert f[1, 2] == 255 and (f[:3][~np.asarray(target)] <= 254).all()
    np.testing.assert_array_equal(f[0], [0, 127, 254, 64])
    np.testing.assert_array_equal(f[3], [1, 35, 100, 20])  # 0.1 m per unit
    dec = np.asarray(decode_frame(f, st))
    assert dec[1, 2] == 255.0 and abs(dec[0, 1] - 0.5) < 0.01
    np.testing.assert_allclose(dec[3], [0.1, 3.5, 10.0, 2.0], atol=1e-6)
    plain = DqnObsStatic(camera=st.camera, lidar=st.lidar, mark_target=False)
    fp = np.asarray(encode_frame(grey, target, ranges, plain))
    assert fp[1, 2] == 255 and fp[0, 2] == 255 and fp[0, 1] == 128  # 1.0 -> 255, no marking


def test_frame_stack():
    f0, f1 = jnp.zeros((3, 2), jnp.uint8), jnp.ones((3, 2), jnp.uint8)
    s = stack_reset(f0)
    assert s.shape == (3, 2, 4) and s.dtype == jnp.uint8
    s = stack_push(stack_push(s, f1), 2 * f1)
    np.testing.assert_array_equal(np.asarray(s)[0, 0], [0, 0, 1, 2])  # newest last


def test_dqn_observation_in_scene():
    sc = load_scene("room8")
    spawn, target = (1.0, 1.0), sc.mj_model.body_pos[sc.info.target_body][:2]
    lidar = LidarStatic(n_beams=16, round_m=0.1)
    st = DqnObsStatic(camera=CameraStatic(width=16, height=16), lidar=lidar)
    obs = make_dqn_observer(sc, st)
    data = posed_data(sc, [(*spawn, facing(spawn, target)), (0.0, 0.0, 0.0)])
    fr = np.asarray(quick_jit(jax.vmap(lambda d: observe(obs, sc.mjx_model, d)), data)(data))
    assert fr.shape == (2, 17, 16) and fr.dtype == np.uint8
    assert (fr[0, :16] == 255).any() and not (fr[1, :16] == 255).any()  # target seen / not
    assert (fr[:, 16] == 100).any()  # walls beyond 3.5 m read 10 m
    with pytest.raises(ValueError, match="one beam per image column"):
        DqnObsStatic(camera=CameraStatic(width=16, height=16))


def test_robot_view_png(tmp_path):
    # the sensors render the arrays, io (which imports no sensor) draws them
    from homing_jax.io.images import write_view_png
    from homing_jax.sensors.views import robot_view

    view = robot_view("room8", width=16, height=12, n_beams=8)
    assert view.rgb.shape == (12, 16, 3) and view.depth.shape == (12, 16)
    assert view.ranges.shape == view.in_range.shape == view.beam_angles.shape == (8,)
    assert (view.seg >= 0).any() and view.seg.max() < view.scene.mj_model.ngeom
    assert (view.ranges[~view.in_range] == 3.5).all() and (view.ranges <= 3.5).all()
    out = write_view_png(view, tmp_path / "pics" / "view.png", dpi=40)
    assert out.is_file() and out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
