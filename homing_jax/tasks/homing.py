"""The report's homing task (001): drive to a green target hidden somewhere in a room.

Robot and target spawn at two distinct ``spawn_*`` sites of the scene, the robot with a random
yaw. Reaching the target (centre distance below ``hyper.target_radius_m``) is terminal (+100),
a collision is terminal (-100), ``static.max_steps`` moves truncate (60 in room8, 100 in
room10_partitions). The reward system is a registered name (see ``homing_jax.rewards``).

Observation modes (static ``obs``):
  * ``"state"``: privileged float vector ``[d/10, cos b, sin b, v, w]`` (distance and bearing of
    the target, body speeds): cheap, for tests and for checking the learners.
  * ``"camera_lidar"``: the report's uint8 85x84 frame (grey image with target pixels marked,
    plus a lidar row), added by the sensors module when present.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
from flax import struct
from mujoco import mjx

from homing_jax.learners.base import ObsSpec
from homing_jax.rewards import RewardHyper, RewardInputs, get_reward
from homing_jax.sim import robot
from homing_jax.sim.robot import DriveHyper
from homing_jax.sim.scene import Scene, load_scene
from homing_jax.tasks.core import RobotTask, RobotTaskStatic

Array = jax.Array

# Named discrete action sets: tuples of (linear-speed factor, angular speed rad/s).
ACTION_SETS: dict[str, tuple[tuple[float, float], ...]] = {
    # the report's final approach: constant linear speed, five steering rates
    "steer5": ((1.0, -0.6), (1.0, -0.3), (1.0, 0.0), (1.0, 0.3), (1.0, 0.6)),
    # the earlier three steering rates
    "steer3": ((1.0, -0.3), (1.0, 0.0), (1.0, 0.3)),
    # the first approach: forward, backward, rotate left/right, stop
    "basic": ((1.0, 0.0), (-1.0, 0.0), (0.0, 0.6), (0.0, -0.6), (0.0, 0.0)),
}


def get_action_set(name: str) -> tuple[tuple[float, float], ...]:
    """Return the action set ``name`` (a KeyError lists the known names)."""
    if name not in ACTION_SETS:
        raise KeyError(f"unknown action set '{name}'; known: {', '.join(sorted(ACTION_SETS))}")
    return ACTION_SETS[name]


@dataclasses.dataclass(frozen=True)
class HomingStatic(RobotTaskStatic):
    """Static config of the homing task.

    Attributes:
        scene: scene name or MJCF path.
        action_set: name in ``ACTION_SETS``.
        reward: registered reward system name.
        obs: observation mode (see module docstring).
        fov_deg: horizontal field of view used for ``in_sight`` in the ``state`` mode.
    """

    scene: str = "room8"
    action_set: str = "steer5"
    reward: str = "max_distance"
    obs: str = "state"
    fov_deg: float = 62.2

    def __post_init__(self):
        super().__post_init__()
        get_action_set(self.action_set)
        get_reward(self.reward)
        if self.obs not in OBS_MODES:
            raise KeyError(f"unknown obs mode '{self.obs}'; known: {', '.join(OBS_MODES)}")


@struct.dataclass
class HomingHyper:
    """Traced parameters of the homing task.

    Attributes:
        speed_m_s: linear speed of the actions (report: 0.3; 0.15 available).
        target_radius_m: success distance between robot and target centres.
        drive: actuation noise.
        reward: reward weights.
    """

    speed_m_s: float | Array = 0.3
    target_radius_m: float | Array = 0.5
    drive: DriveHyper = DriveHyper()
    reward: RewardHyper = RewardHyper()


@struct.dataclass
class HomingState:
    """Task state: the target position and the distance before the last move."""

    target_xy: Array
    prev_distance_m: Array


def _wrap(a: Array) -> Array:
    return jnp.arctan2(jnp.sin(a), jnp.cos(a))


def target_geometry(data: mjx.Data, task: HomingState, info) -> tuple[Array, Array]:
    """(distance_m, bearing_rad) of the target from the robot after ``data``."""
    p = robot.pose(data, info)
    d = task.target_xy - p[:2]
    return jnp.linalg.norm(d), _wrap(jnp.arctan2(d[1], d[0]) - p[2])


def _obs_state(task_obj, key, model, data, task, hyper):
    dist, bearing = target_geometry(data, task, task_obj.info)
    vel = robot.body_velocity(data, task_obj.info)
    return jnp.stack([dist / 10.0, jnp.cos(bearing), jnp.sin(bearing), vel[0], vel[1]])


OBS_MODES: dict[str, Any] = {"state": (_obs_state, ObsSpec(shape=(5,), dtype=jnp.float32))}


class HomingTask(RobotTask):
    """MJX homing env. Build with :func:`make_homing` or ``HomingTask(scene, static)``."""

    def __init__(self, scene: Scene, static: HomingStatic):
        if scene.info.spawn_xy.shape[0] < 2:
            raise ValueError(f"{scene.info.path}: homing needs >= 2 spawn sites")
        super().__init__(scene, static)
        self.actions = jnp.asarray(get_action_set(static.action_set), jnp.float32)
        self.num_actions = int(self.actions.shape[0])
        self.reward_fn = get_reward(static.reward)
        self._observe_fn, self.obs_spec = OBS_MODES[static.obs]
        self._spawns = jnp.asarray(scene.info.spawn_xy)

    def default_hyper(self) -> HomingHyper:
        """The report's values."""
        return HomingHyper()

    def command(self, action, hyper):
        a = self.actions[action]
        return a[0] * hyper.speed_m_s, a[1]

    def spawn(self, key, hyper, model, data):
        k_i, k_j, k_yaw = jax.random.split(key, 3)
        n = self._spawns.shape[0]
        i = jax.random.randint(k_i, (), 0, n)
        # a distinct target site: shift by 1..n-1
        j = (i + jax.random.randint(k_j, (), 1, n)) % n
        yaw = jax.random.uniform(k_yaw, (), minval=-jnp.pi, maxval=jnp.pi)
        xy, txy = self._spawns[i], self._spawns[j]
        data = robot.set_pose(data, self.info, xy[0], xy[1], yaw, jnp.float32(0.0))
        mocap = data.mocap_pos.at[self.info.target_mocap].set(jnp.stack([txy[0], txy[1], 0.0]))
        data = data.replace(mocap_pos=mocap)
        return data, HomingState(target_xy=txy, prev_distance_m=jnp.linalg.norm(txy - xy))

    def observe(self, key, model, data, task_state, hyper):
        return self._observe_fn(self, key, model, data, task_state, hyper)

    def reward_inputs(self, state, data, task, action, collided, hyper) -> RewardInputs:
        """Assemble :class:`RewardInputs` for the move that produced ``data``."""
        dist, bearing = target_geometry(data, task, self.info)
        half_fov = jnp.deg2rad(self.static.fov_deg) / 2
        return RewardInputs(
            pose=robot.pose(data, self.info),
            velocity=robot.body_velocity(data, self.info),
            target_xy=task.target_xy,
            target_distance_m=dist,
            prev_target_distance_m=task.prev_distance_m,
            target_bearing_rad=bearing,
            in_sight=jnp.abs(bearing) < half_fov,
            lidar=jnp.zeros((0,), jnp.float32),
            collision=collided,
            reached=dist < hyper.target_radius_m,
            step=state.step,
            action=action,
        )

    def judge(self, state, data, task, action, collided, hyper):
        x = self.reward_inputs(state, data, task, action, collided, hyper)
        reward, terms = self.reward_fn(x, hyper.reward)
        terminated = x.reached | x.collision
        metrics = {f"reward/{k}": v for k, v in terms.items()}
        metrics["success"] = x.reached.astype(jnp.float32)
        metrics["target_distance_m"] = x.target_distance_m
        return task.replace(prev_distance_m=x.target_distance_m), reward, terminated, metrics


def make_homing(scene: str = "room8", contact: str = "pairs", **static_kwargs) -> HomingTask:
    """Build a :class:`HomingTask` for ``scene`` (other :class:`HomingStatic` fields as kwargs)."""
    static = HomingStatic(scene=scene, **static_kwargs)
    return HomingTask(load_scene(scene, contact=contact), static)
