"""Sensor work per env call: counted render and scan traces, and one frame for obs and reward.

The counters wrap every binding of the camera's ``render`` (and ``render_grey_u8``) and the
lidar's ``scan`` and count Python calls while a vmapped ``reset`` / ``step`` is traced (no
compile): under ``vmap`` both sides of a ``jnp.where`` run, so each trace is one render of
every env per call.
"""

import collections
import types

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from mujoco import mjx
from sensor_helpers import jit_quick

from homing_jax.sensors import camera, lidar, observation
from homing_jax.sim import robot
from homing_jax.tasks import core, facing, homing, homing_obs

N = 2


@pytest.fixture
def counts(monkeypatch):
    """Counter of ``render`` / ``scan`` / ``drive`` calls, wherever they are imported."""
    c = collections.Counter()

    def counting(tag, fn):
        def wrapped(*args, **kwargs):
            c[tag] += 1
            return fn(*args, **kwargs)

        return wrapped

    for mod in (camera, observation, homing, homing_obs, facing):
        for name in ("render", "render_grey_u8"):  # the float image or the packed grey frame
            if hasattr(mod, name):
                monkeypatch.setattr(mod, name, counting("render", getattr(mod, name)))
    for mod in (lidar, observation, homing, homing_obs):
        if hasattr(mod, "scan"):
            monkeypatch.setattr(mod, "scan", counting("scan", mod.scan))
    for mod in (core, facing):
        monkeypatch.setattr(mod, "drive", counting("drive", mod.drive))
    # Only the counts matter here: drive runs its own code, but MJX's physics step is the
    # identity. Tracing the solver's substep loop is most of these tests' time (7 of 8 s for
    # a facing step) and holds no sensor call.
    monkeypatch.setattr(robot, "mjx", types.SimpleNamespace(step=lambda model, data: data))
    return c


def _trace(env, counts):
    """Counts while tracing a vmapped reset, then a vmapped step."""
    hyper, model = env.default_hyper(), env.scene.mjx_model
    keys = jax.random.split(jax.random.PRNGKey(0), N)
    counts.clear()
    state, _ = jax.eval_shape(jax.vmap(env.reset, (0, None, None)), keys, hyper, model)
    at_reset = dict(counts)
    counts.clear()
    step = jax.vmap(env.step, (0, 0, 0, None, None))
    jax.make_jaxpr(step)(keys, state, jnp.zeros((N,), jnp.int32), hyper, model)
    return at_reset, dict(counts)


@pytest.mark.parametrize("mode, renders", [("next_step", 1), ("same_step", 2)])
def test_homing_camera_lidar_renders_once_per_call(room8, counts, mode, renders):
    static = homing.HomingStatic(obs="camera_lidar", image_px=8, autoreset=mode)
    env = homing.HomingTask(room8, static)
    at_reset, at_step = _trace(env, counts)
    # reset: one render and one scan for obs and metrics, and no physics (no traced step)
    assert at_reset == {"render": 1, "scan": 1}
    # step: observation, in-sight reward term and lidar reward term share one render and scan;
    # same_step pays a second pair for the fresh spawn's observation
    assert at_step == {"render": renders, "scan": renders, "drive": 1}


def test_homing_lidar_scans_once_per_call(room8, counts):
    env = homing.HomingTask(room8, homing.HomingStatic(obs="lidar", image_px=8))
    at_reset, at_step = _trace(env, counts)
    assert at_reset == {"scan": 1} and at_step == {"scan": 1, "drive": 1}


@pytest.mark.parametrize("mode, renders", [("next_step", 1), ("same_step", 2)])
def test_facing_renders(counts, mode, renders):
    from homing_jax.sim.scene import load_scene

    static = facing.FacingStatic(camera=camera.CameraStatic(width=8, height=8), autoreset=mode)
    env = facing.FacingTask(load_scene("facing_arena"), static)
    at_reset, at_step = _trace(env, counts)
    assert at_reset == {"render": 1}
    assert at_step == {"render": renders, "drive": 1}  # the turn and the settle: one loop


def test_facing_defaults_to_same_step():
    # its trainers pair consecutive Timesteps into transitions (see FacingStatic)
    assert facing.FacingStatic().autoreset == "same_step"
    assert homing.HomingStatic().autoreset == "next_step"
    with pytest.raises(ValueError, match="autoreset"):
        homing.HomingStatic(autoreset="never")


def test_one_frame_feeds_obs_and_reward(room8):
    """The shared render gives the frame of ``sensors.observation`` and the reward's readings."""
    env = homing.HomingTask(room8, homing.HomingStatic(obs="camera_lidar", image_px=16))
    hyper, model = env.default_hyper(), env.scene.mjx_model

    @jit_quick  # one compile for every yaw: a loop over single-robot probes
    def probe(key, yaws):
        state, _ = env.reset(key, hyper, model)

        def at(yaw):
            xy = robot.pose(state.data, env.info)[:2]
            d = robot.set_pose(state.data, env.info, xy[0], xy[1], yaw, 0.0)
            data = mjx.kinematics(model, d)
            sensed = env.sense(None, model, data, state.task, hyper)
            frame = observation.observe(env.observer, model, data)
            img = camera.render(env.camera, model, data)
            return sensed, frame, img.target, lidar.scan(env.lidar, model, data)

        return jax.lax.map(at, yaws)

    yaws = jnp.asarray(np.linspace(-np.pi, np.pi, 8, endpoint=False), jnp.float32)
    sensed, frames, targets, scans = jax.tree.map(np.asarray, probe(jax.random.PRNGKey(1), yaws))
    seen = []
    for i in range(len(yaws)):  # facing the target at some yaw
        np.testing.assert_array_equal(sensed.obs[i], np.roll(frames[i], 1, axis=0))
        in_sight = bool(sensed.readings.in_sight[i])
        assert in_sight == bool(targets[i].any())
        assert in_sight == bool((sensed.obs[i][1:] == 255).any())
        np.testing.assert_array_equal(sensed.readings.lidar_m[i], scans[i])
        seen.append(in_sight)
    assert any(seen) and not all(seen)
