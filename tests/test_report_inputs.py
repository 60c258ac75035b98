"""The DQN report's stated values as the homing defaults (issue: remove the untested departures):
the network input on the report's scale, a fixed target colour, the Pi camera's vertical field
of view, the 3 m lidar, and a collision that restarts from the episode's start."""

import math

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx
from sensor_helpers import jit_quick, posed_data, quick_jit

from homing_jax.learners.networks import make_network, report_input
from homing_jax.sensors.camera import CameraStatic, make_camera, pixel_slopes, render
from homing_jax.sensors.lidar import scan
from homing_jax.sim import robot
from homing_jax.sim.scene import load_scene
from homing_jax.tasks.homing import TARGET_GREEN, HomingStatic, HomingTask

# room8: robot at the centre facing the target at (2.8, 2.8)
FACING_TARGET = [(0.0, 0.0, math.pi / 4)]


def _recoloured(scene, rgb):
    """room8's mjx model with the target geom's colour set to ``rgb`` (its own rgba, no
    material), and the C model it came from."""
    m = scene.mj_model.__copy__()
    g = scene.info.target_geoms[0]
    m.geom_matid[g] = -1
    m.geom_rgba[g] = (*rgb, 1.0)
    return mjx.put_model(m)


@pytest.fixture(scope="module")
def room8():
    return load_scene("room8")


def test_target_mark_follows_the_configured_colour_not_the_geom(room8):
    """A target recoloured blue is not marked when the camera looks for the report's green; a
    camera that reads the target geom's colour ("geom", None) still marks it."""
    data = posed_data(room8, FACING_TARGET)
    blue = _recoloured(room8, (0.1, 0.1, 0.85))
    fixed = make_camera(room8, CameraStatic(width=32, height=24, target_rgb=TARGET_GREEN))
    by_geom = make_camera(room8, CameraStatic(width=32, height=24, target_rgb=None))

    def both(m, d):
        return render(fixed, m, d), render(by_geom, m, d)

    run = quick_jit(jax.vmap(both, (None, 0)), room8.mjx_model, data)
    green_f, green_g = jax.tree.map(np.asarray, run(room8.mjx_model, data))
    blue_f, blue_g = jax.tree.map(np.asarray, run(blue, data))
    tgt = np.isin(green_f.seg[0], room8.info.target_geoms)
    assert tgt.sum() >= 10, tgt.sum()
    # the scene's own green target: both cameras mark exactly its pixels
    np.testing.assert_array_equal(green_f.target[0], tgt)
    np.testing.assert_array_equal(green_g.target[0], tgt)
    # recoloured blue: the fixed-colour camera marks nothing, the geom-reading camera all of it
    assert np.isin(blue_f.seg[0], room8.info.target_geoms).sum() == tgt.sum()
    assert not blue_f.target[0].any()
    np.testing.assert_array_equal(blue_g.target[0], tgt)


def test_fixed_colour_marks_a_green_distractor_that_the_geom_camera_then_misses(room8):
    """Recolour the target blue and paint a wall the report's green: the fixed camera marks the
    wall (the report's flat B.2.4 failure), the geom camera the blue target only."""
    m = room8.mj_model.__copy__()
    g = room8.info.target_geoms[0]
    m.geom_matid[g], m.geom_rgba[g] = -1, (0.1, 0.1, 0.85, 1.0)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    wall = min(room8.info.obstacle_geoms, key=lambda i: d.geom_xpos[i][0])  # the wall at -x
    m.geom_matid[wall], m.geom_rgba[wall] = -1, (*TARGET_GREEN, 1.0)
    mx = mjx.put_model(m)
    cams = [
        make_camera(room8, CameraStatic(width=32, height=24, target_rgb=rgb))
        for rgb in (TARGET_GREEN, None)
    ]
    data = posed_data(room8, [*FACING_TARGET, (0.0, 0.0, math.pi)])  # the target; the -x wall
    run = quick_jit(jax.vmap(lambda d: [render(c, mx, d) for c in cams]), data)
    fixed, by_geom = jax.tree.map(np.asarray, run(data))
    on_wall = fixed.seg == wall
    on_target = np.isin(fixed.seg, room8.info.target_geoms)
    assert on_wall.sum() >= 20 and on_target.sum() >= 5
    assert fixed.target[on_wall].all() and not fixed.target[on_target].any()
    assert by_geom.target[on_target].all() and not by_geom.target[on_wall].any()


def test_pi_camera_vertical_fov():
    st = CameraStatic(width=84, height=84, hfov_deg=62.2, vfov_deg=48.8)
    u, v = pixel_slopes(st)
    # the outer pixel centres sit half a pixel inside the fov edges
    assert u[0] == pytest.approx(math.tan(math.radians(31.1)) * 83 / 84, rel=1e-5)
    assert v[0] == pytest.approx(math.tan(math.radians(24.4)) * 83 / 84, rel=1e-5)
    square = pixel_slopes(CameraStatic(width=84, height=84, hfov_deg=62.2))[1]
    assert square[0] == pytest.approx(u[0], rel=1e-6)  # square pixels: 62.2 deg vertical
    assert HomingStatic().vfov_deg == 48.8
    with pytest.raises(ValueError, match="vfov_deg"):
        CameraStatic(vfov_deg=180.0)


def test_report_input_decodes_the_frame():
    # frame [H + 1, W, C] = [3, 2, 1]: lidar row on top (0.1 m units), then grey bytes
    f = np.array([[30, 100], [254, 255], [127, 0]], np.uint8)[..., None]
    x = np.asarray(report_input(jnp.asarray(f)))[..., 0]
    np.testing.assert_allclose(x, [[3.0, 10.0], [1.0, 255.0], [0.5, 0.0]], rtol=1e-6)
    net = make_network("nature_cnn", (85, 84, 4), 5, input_scale="report", weight_init="uniform")
    params = net.init(jax.random.key(0), jnp.zeros((1, 85, 84, 4), jnp.uint8))
    leaves = jax.tree.leaves(params)
    assert all(float(jnp.max(jnp.abs(w))) <= 0.01 for w in leaves)  # U[-0.01, 0.01]
    with pytest.raises(ValueError, match="input_scale"):
        make_network("nature_cnn", (84, 84, 4), 5, input_scale="report")
    with pytest.raises(ValueError, match="input_scale"):
        make_network("nature_cnn", (85, 84, 4), 5, input_scale="bytes")


def test_lidar_range_is_three_metres(room8):
    env = HomingTask(room8, HomingStatic(obs="lidar", image_px=84))
    assert env.lidar.static.max_range_m == 3.0
    # robot at the centre: every wall is 4 m away (beyond 3 m), so every beam reads 10
    data = posed_data(room8, [(0.0, 0.0, 0.3)])
    ranges = np.asarray(
        quick_jit(jax.vmap(lambda d: scan(env.lidar, room8.mjx_model, d)), data)(data)
    )
    far = HomingTask(room8, HomingStatic(obs="lidar", image_px=84, lidar_range_m=4.5))
    r45 = np.asarray(quick_jit(jax.vmap(lambda d: scan(far.lidar, room8.mjx_model, d)), data)(data))
    # walls 4.0-4.3 m away: a 4.5 m lidar measures them, the report's 3 m one reads 10 m
    seen = (r45[0] > 3.0) & (r45[0] < 10.0)
    assert seen.sum() >= 40, r45
    assert (ranges[0][seen] == 10.0).all()
    assert np.all(ranges[0][r45[0] <= 3.0] == r45[0][r45[0] <= 3.0])


def _crash_then_reset(env, keys):
    """Place robots 1.2 m from a wall facing it and drive straight for 7 calls (one robot per
    key): each crashes within 5, the next call resets. Returns the states after the 7 calls and
    whether each episode ended and collided."""
    hyper, model = env.default_hyper(), env.scene.mjx_model
    start = jnp.array([-2.8, 0.0, math.pi])
    target = jnp.array([2.8, 2.8])

    def run(key):
        state, _ = env.reset(key, hyper, model)
        data, task = env.place(state.data, start, target)
        state = state.replace(data=mjx.kinematics(model, data), task=task)

        def body(carry, k):
            st, ended, collided = carry
            st, ts = env.step(k, st, jnp.int32(2), hyper, model)  # straight ahead
            return (st, ended | ts.done, collided | (ts.metrics["collision"] > 0)), None

        init = (state, jnp.bool_(False), jnp.bool_(False))
        return jax.lax.scan(body, init, jax.random.split(key, 7))[0]

    return jit_quick(jax.vmap(run))(keys)  # one compile for every robot


@pytest.mark.parametrize("mode", ["initial", "new"])
def test_collision_resets_to_the_initial_position(room8, mode):
    env = HomingTask(room8, HomingStatic(obs="state", collision_reset=mode))
    state, ended, collided = _crash_then_reset(env, jax.random.split(jax.random.key(0), 4))
    assert np.all(ended) and np.all(collided)
    pose = np.asarray(jax.vmap(lambda d: robot.pose(d, env.info))(state.data))
    target, step = np.asarray(state.task.target_xy), np.asarray(state.step)
    assert (step <= 3).all()  # the crash came within 5 moves: a new episode is under way
    again = (np.abs(pose[:, 1]) < 1e-3) & (np.abs(np.abs(pose[:, 2]) - math.pi) < 1e-3)
    again &= np.all(np.abs(target - [2.8, 2.8]) < 1e-6, axis=1)
    if mode == "initial":
        # restarted at the start pose, driving towards the wall again: on the line y = 0,
        # facing -x, the same target
        assert again.all(), (pose, target)
    else:  # fresh draws: not every robot gets the same start and target back
        assert not again.all()


def test_report_presets_take_the_report_values():
    from homing_jax.experiments.homing.presets import table1, table2

    for build, batch in ((table1, 32), (table2, 64)):
        trainer, _ = build(n_chunks=1, steps_per_chunk=4)
        net, st = trainer.learner.static.network_kwargs, trainer.static
        assert dict(net) == {"weight_init": "uniform", "input_scale": "report"}
        assert st.learning_starts == batch and st.batch_size == batch and not st.random_warmup
        task = trainer.task.static
        assert task.vfov_deg == 48.8 and task.lidar_range_m == 3.0
        assert task.target_rgb == TARGET_GREEN and task.collision_reset == "initial"
    # the project's earlier values stay one setting away
    cfg = HomingStatic(target_rgb="geom", vfov_deg="square", collision_reset="new")
    assert cfg.target_rgb is None and cfg.vfov_deg is None
    with pytest.raises(ValueError, match="target_rgb"):
        HomingStatic(target_rgb="green")
    with pytest.raises(ValueError, match="vfov_deg"):
        HomingStatic(vfov_deg="tall")
    with pytest.raises(ValueError, match="collision_reset"):
        HomingStatic(collision_reset="respawn")
