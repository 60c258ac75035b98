"""The ``lidar_pose`` homing observation: the ``lidar`` vector plus the robot's odometry pose."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from mujoco import mjx
from sensor_helpers import jit_quick

from homing_jax.sim import robot
from homing_jax.tasks import homing

N_BEAMS = 8
# (x, y, yaw) in room8, yaws on both sides of +-pi/2 and near +-pi
POSES = np.array([[0.0, 0.0, 0.0], [1.3, -2.1, 2.9], [-2.4, 1.7, -1.2], [2.0, 2.5, -3.1]])


@pytest.fixture(scope="module")
def sensed(room8):
    """Obs of the ``lidar_pose`` and ``lidar`` tasks at every pose of ``POSES`` (one compile)."""
    envs = [
        homing.HomingTask(room8, homing.HomingStatic(obs=o, image_px=N_BEAMS))
        for o in ("lidar_pose", "lidar")
    ]
    hyper, model = envs[0].default_hyper(), room8.mjx_model

    @jit_quick
    def probe(key, poses):
        state, _ = envs[0].reset(key, hyper, model)

        def at(p):
            d = robot.set_pose(state.data, envs[0].info, p[0], p[1], p[2], 0.0)
            data = mjx.kinematics(model, d)
            return tuple(e.sense(None, model, data, state.task, hyper).obs for e in envs)

        return jax.lax.map(at, poses)

    obs_pose, obs_lidar = probe(jax.random.PRNGKey(0), jnp.asarray(POSES, jnp.float32))
    return envs, np.asarray(obs_pose), np.asarray(obs_lidar)


def test_spec_and_shape(sensed):
    envs, obs_pose, _ = sensed
    assert envs[0].obs_spec.shape == (N_BEAMS + 9,)
    assert envs[0].obs_spec.dtype == jnp.float32
    assert envs[0].lidar is not None and not envs[0].renders
    assert obs_pose.shape == (len(POSES), N_BEAMS + 9) and obs_pose.dtype == np.float32
    assert np.all(np.isfinite(obs_pose))


def test_last_four_are_the_pose(sensed):
    _, obs_pose, _ = sensed
    x, y, yaw = POSES.T
    want = np.stack([x / 5.0, y / 5.0, np.cos(yaw), np.sin(yaw)], axis=1)
    np.testing.assert_allclose(obs_pose[:, -4:], want, atol=1e-4)


def test_prefix_is_the_lidar_obs(sensed):
    _, obs_pose, obs_lidar = sensed
    assert obs_lidar.shape == (len(POSES), N_BEAMS + 5)
    np.testing.assert_allclose(obs_pose[:, :-4], obs_lidar, atol=1e-6)
    # the lidar part sees the room: not all beams out of range at every pose
    assert np.any(obs_lidar[:, :N_BEAMS] < 0.35)


def test_unknown_obs_lists_known_modes():
    with pytest.raises(KeyError, match="lidar_pose") as e:
        homing.HomingStatic(obs="lidar_posee")
    for name in homing.OBSERVATIONS.names():
        assert name in str(e.value)


def test_trainer_builds_an_mlp_on_it(room8):
    from homing_jax.experiments.homing.build import build_dqn_homing

    env = homing.HomingTask(room8, homing.HomingStatic(obs="lidar_pose", image_px=N_BEAMS))
    tr = build_dqn_homing(env=env, obs="lidar_pose", network="mlp", n_envs=2, replay_size=100)
    rs = tr.replay_static
    assert rs.frame_shape == (N_BEAMS + 9,) and rs.frame_dtype == "float32"
    assert tr.learner.static.obs_shape == (N_BEAMS + 9, 1)
    assert tr.learner.static.network == "mlp"
