"""Procedural layouts: sampling, removal for physics and sensors, spawns, one compile, trainer."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from mujoco import mjx
from sensor_helpers import jit_quick

from homing_jax.engine.loop import as_arrays
from homing_jax.engine.trainer import TrainStatic
from homing_jax.experiments.homing.build import build_dqn_homing
from homing_jax.sensors.camera import CameraStatic, make_camera, render, render_grey_u8
from homing_jax.sensors.lidar import cast_lidar
from homing_jax.sim import robot
from homing_jax.tasks import layouts as lay
from homing_jax.tasks.homing import make_homing

SCENE = "room10_partitions"


@pytest.fixture(scope="module")
def env():
    # lidar obs with 16 beams: the sensors see the layout, the compile stays small
    return make_homing(SCENE, obs="lidar", reward="simple", image_px=16, max_steps=20)


_SAMPLERS = {}


def _sample(env, static, key, n=None):
    """Sample with one compiled sampler per ``(env, static, n)``, shared by the tests."""
    fn = _SAMPLERS.get((env, static, n))
    if fn is None:
        if n is None:
            fn = jax.jit(lambda k: lay.sample_layout(k, env.scene, static))
        else:
            fn = jax.jit(lambda k: lay.sample_layouts(k, env.scene, static, n))
        _SAMPLERS[env, static, n] = fn
    return fn(key)


def _committed(model):
    """``model`` with every array committed to the device, like ``scene.mjx_model``: layout
    models hold a few uncommitted arrays, and jit compiles again for a committed/uncommitted
    mix it has not seen."""
    return jax.device_put(model, jax.devices()[0])


@pytest.fixture(scope="module")
def reset(env):
    """One compiled vmapped reset (keys batched, the model shared) for the render tests."""
    return jit_quick(jax.vmap(env.reset, (0, None, None)))


def test_two_layouts_differ_and_keep_shapes(env):
    st = lay.LayoutStatic()
    (a, sa), (b, sb) = (_sample(env, st, jax.random.PRNGKey(i)) for i in (0, 1))
    parts = np.asarray(lay.partition_geoms(env.scene, st))
    assert len(parts) == 4
    assert not np.allclose(a.geom_pos[parts], b.geom_pos[parts])
    assert not np.allclose(sa, sb)
    assert not np.allclose(a.geom_rgba, b.geom_rgba)
    m = env.scene.mj_model
    assert a.geom_pos.shape == m.geom_pos.shape and a.site_pos.shape == m.site_pos.shape
    # only partitions move; the outer walls stay where they are
    walls = np.asarray([g for g in env.info.obstacle_geoms if g not in parts])
    np.testing.assert_allclose(a.geom_pos[walls], m.geom_pos[walls])


def test_layout_model_renders_like_the_scene(env, reset):
    st = lay.LayoutStatic()
    cam = make_camera(env.scene, CameraStatic(width=12, height=12))
    data = reset(
        jax.random.split(jax.random.PRNGKey(3), 2), env.default_hyper(), env.scene.mjx_model
    )[0].data
    base = _committed(lay.layout_model(env.scene, st))
    f = jit_quick(jax.vmap(lambda m, d: render(cam, m, d).grey, (None, 0)))
    np.testing.assert_allclose(f(base, data), f(env.scene.mjx_model, data), atol=1e-6)
    assert f._cache_size() == 1


def test_removed_partition_is_not_hit_nor_collided(env):
    # every partition removed, nothing else changed
    st = lay.LayoutStatic(shift_m=0.0, length_scale=(1.0, 1.0), p_remove=1.0, colour_jitter=0.0)
    fields, _ = _sample(env, st, jax.random.PRNGKey(0))
    assert bool(jnp.all(fields.removed))
    parts = set(lay.partition_geoms(env.scene, st))
    base = lay.layout_model(env.scene, st)
    removed_model = _committed(lay.apply_layout(base, fields))
    info, hyper = env.info, env.default_hyper()
    cam = make_camera(env.scene, CameraStatic(width=16, height=16))

    @jit_quick
    def probe(model, x, y, yaw):
        data = robot.set_pose(env._data0, info, x, y, yaw, jnp.float32(0.0))
        data = mjx.kinematics(model, data)
        _, hits = cast_lidar(env.lidar, model, data)
        seg = render(cam, model, data).seg
        _, collided = robot.drive(
            jax.random.PRNGKey(0), model, data, 0.0, 0.0, info, env.static.drive, hyper.drive
        )
        return hits.geom, seg, collided

    # robot 0.4 m south of partition_0 (y = 1.5) facing it, then on top of it
    near = (jnp.float32(-2.5), jnp.float32(1.0), jnp.float32(np.pi / 2))
    on = (jnp.float32(-2.5), jnp.float32(1.5), jnp.float32(0.0))
    g0, seg0, _ = probe(env.scene.mjx_model, *near)
    assert parts & set(np.asarray(g0).tolist()) and parts & set(np.asarray(seg0).ravel().tolist())
    assert bool(probe(env.scene.mjx_model, *on)[2])
    g1, seg1, _ = probe(removed_model, *near)
    assert not parts & set(np.asarray(g1).tolist())
    assert not parts & set(np.asarray(seg1).ravel().tolist())
    assert not bool(probe(removed_model, *on)[2])
    assert probe._cache_size() == 1  # the scene and the layout model share one program


def test_spawn_points_are_never_inside_an_obstacle(env):
    st = lay.LayoutStatic()
    fields = _sample(env, st, jax.random.PRNGKey(7), n=64)
    sites = lay.spawn_sites(env.scene)
    m = env.scene.mj_model
    r = float(m.geom_size[env.info.bumper_geom, 0])
    for i in range(64):
        xy = np.asarray(fields.site_pos[i, sites, :2])
        for g in env.info.obstacle_geoms:  # room10: axis-aligned boxes on the world body
            p, s = np.asarray(fields.geom_pos[i, g]), np.asarray(fields.geom_size[i, g])
            q = np.maximum(np.abs(xy - p[:2]) - s[:2], 0.0)
            assert (np.hypot(q[:, 0], q[:, 1]) > r).all(), (i, g)
        d = np.linalg.norm(xy[:, None] - xy[None], axis=-1) + 1e9 * np.eye(len(xy))
        assert d.min() > env.default_hyper().target_radius_m


def test_column_fast_path_stays_exact_on_layouts(env, reset):
    st = lay.LayoutStatic()
    fields, _ = _sample(env, st, jax.random.PRNGKey(5))
    model = _committed(lay.apply_layout(lay.layout_model(env.scene, st), fields))
    fast = make_camera(env.scene, CameraStatic(width=12, height=12))
    slow = make_camera(env.scene, CameraStatic(width=12, height=12, fast=False))
    # the batched reset with the one key PRNGKey(2): that key's single-env reset
    data = reset(jax.random.PRNGKey(2)[None], env.default_hyper(), model)[0].data
    data = jax.tree.map(lambda x: x[0], data)
    a, b, (grey_u8, target) = jit_quick(
        lambda m, d: (render(fast, m, d), render(slow, m, d), render_grey_u8(fast, m, d))
    )(model, data)
    np.testing.assert_array_equal(a.seg, b.seg)
    np.testing.assert_allclose(a.depth, b.depth, rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(a.grey, b.grey, atol=1e-4)
    # the packed DQN grey frame sees the layout's own colours: the bytes of encoding a.grey
    ref = np.where(a.target, 255, np.round(254 * np.clip(np.asarray(a.grey), 0, 1)))
    np.testing.assert_array_equal(np.asarray(grey_u8), ref.astype(np.uint8))
    np.testing.assert_array_equal(np.asarray(target), np.asarray(a.target))


def test_vmapped_step_over_layouts_compiles_once(env):
    st = lay.LayoutStatic()
    base = lay.layout_model(env.scene, st)
    hyper, n = env.default_hyper(), 4

    @jit_quick
    def reset_and_step(key, fields):
        model = lay.apply_layout(base, fields)
        axes = lay.model_axes(model)
        k0, k1 = jax.random.split(key)
        s, _ = jax.vmap(env.reset, (0, None, axes))(jax.random.split(k0, n), hyper, model)
        act = jnp.zeros((n,), jnp.int32)
        s, ts = jax.vmap(env.step, (0, 0, 0, None, axes))(
            jax.random.split(k1, n), s, act, hyper, model
        )
        xy = jax.vmap(robot.pose, (0, None))(s.data, env.info)[:, :2]
        return ts, s.task.target_xy, xy

    sites = lay.spawn_sites(env.scene)
    for seed in (0, 1):
        fields = _sample(env, st, jax.random.PRNGKey(seed), n=n)
        ts, target, _ = reset_and_step(jax.random.PRNGKey(9), fields)
        assert np.isfinite(np.asarray(ts.obs)).all() and np.isfinite(np.asarray(ts.reward)).all()
        # every env's target sits at one of its own layout's spawn points
        sp = np.asarray(fields.site_pos[:, sites, :2])
        dist = np.linalg.norm(sp - np.asarray(target)[:, None], axis=-1).min(axis=1)
        np.testing.assert_allclose(dist, 0.0, atol=1e-5)
    assert reset_and_step._cache_size() == 1


def test_trainer_with_layouts_runs_a_chunk():
    tr = build_dqn_homing(
        scene=SCENE,
        obs="state",
        reward="simple",
        max_steps=20,
        network_kwargs={"hidden_sizes": (16,)},
        n_envs=4,
        steps_per_chunk=10,
        n_chunks=1,
        replay_size=400,
        batch_size=8,
        learning_starts=16,
        strategy="episodic",
        n_episodes=10,
        layouts={"p_remove": 0.5, "length_scale": [0.8, 1.2]},
    )
    layouts = tr.static.layouts
    assert isinstance(layouts, lay.LayoutStatic) and layouts.length_scale == (0.8, 1.2)
    assert layouts.p_remove == 0.5
    hyper = as_arrays(tr.default_hyper())
    carry = jit_quick(tr.init)(jax.random.PRNGKey(0), hyper)  # compiled: not op by op
    assert carry.layout.geom_pos.shape[0] == 4
    carry, m = jit_quick(tr.run_chunk)(carry, hyper)  # a 10-move chunk: cheap to run
    for k, v in m.items():
        assert np.isfinite(np.asarray(v)).all(), k
    assert float(m["env_steps"][0]) == 40.0 and float(m["updates"][0]) > 0
    # the off default keeps no layout in the carry
    assert TrainStatic().layouts is None
