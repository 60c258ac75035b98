"""The homing task's observation modes and the readings its judge takes from the same render.

A mode (:class:`ObservationMode`, registered in :data:`OBSERVATIONS` by
:func:`register_observation`) senses one state once: the observation and the
:class:`HomingReadings` (``in_sight``, lidar ranges) the reward needs. The modes
(``state``, ``lidar``, ``lidar_pose``, ``camera_lidar``, ``camera_lidar_idmask_privileged``) are
described in :mod:`homing_jax.tasks.homing`.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
from flax import struct
from mujoco import mjx

from homing_jax.registry import Registry
from homing_jax.sensors.lidar import LidarStatic, scan
from homing_jax.sensors.observation import observe_parts
from homing_jax.sim import robot
from homing_jax.tasks.core import Sensed
from homing_jax.types import ObsSpec

Array = jax.Array


def _wrap(a: Array) -> Array:
    return jnp.arctan2(jnp.sin(a), jnp.cos(a))


def target_geometry(data: mjx.Data, task: Any, info) -> tuple[Array, Array]:
    """(distance_m, bearing_rad) of the target from the robot after ``data``."""
    p = robot.pose(data, info)
    d = task.target_xy - p[:2]
    return jnp.linalg.norm(d), _wrap(jnp.arctan2(d[1], d[0]) - p[2])


@struct.dataclass
class HomingReadings:
    """Raw readings of one state that the reward sees besides the observation.

    Attributes:
        in_sight: bool, the target is visible (camera target mask non-empty when the task
            renders; otherwise inside the horizontal field of view).
        lidar_m: ``[n_beams]`` lidar ranges in m (``[0]`` in the ``state`` mode).
    """

    in_sight: Array
    lidar_m: Array


def _state_vector(task_obj, data, task):
    dist, bearing = target_geometry(data, task, task_obj.info)
    vel = robot.body_velocity(data, task_obj.info)
    return jnp.stack([dist / 10.0, jnp.cos(bearing), jnp.sin(bearing), vel[0], vel[1]])


def _in_fov(task_obj, data, task):
    _, bearing = target_geometry(data, task, task_obj.info)
    return jnp.abs(bearing) < jnp.deg2rad(task_obj.static.fov_deg) / 2


def _sense_state(task_obj, key, model, data, task, hyper) -> Sensed:
    readings = HomingReadings(_in_fov(task_obj, data, task), jnp.zeros((0,), jnp.float32))
    return Sensed(_state_vector(task_obj, data, task), readings)


def _sense_lidar(task_obj, key, model, data, task, hyper) -> Sensed:
    ranges = scan(task_obj.lidar, model, data)
    obs = jnp.concatenate([ranges / 10.0, _state_vector(task_obj, data, task)])
    return Sensed(obs, HomingReadings(_in_fov(task_obj, data, task), ranges))


def _pose_vector(task_obj, data):
    p = robot.pose(data, task_obj.info)
    return jnp.stack([p[0] / 5.0, p[1] / 5.0, jnp.cos(p[2]), jnp.sin(p[2])])


def _sense_lidar_pose(task_obj, key, model, data, task, hyper) -> Sensed:
    sensed = _sense_lidar(task_obj, key, model, data, task, hyper)
    return sensed.replace(obs=jnp.concatenate([sensed.obs, _pose_vector(task_obj, data)]))


def _sense_camera_lidar(task_obj, key, model, data, task, hyper) -> Sensed:
    # the DQN frame of sensors.observation, built here from one render and one scan so the
    # reward gets the same target mask and ranges (the report: in sight = target pixels seen)
    frame, target, ranges = observe_parts(task_obj.observer, model, data)
    frame = jnp.concatenate([frame[-1:], frame[:-1]], axis=0)  # lidar row on top, see docstring
    return Sensed(frame, HomingReadings(jnp.any(target), ranges))


def report_lidar(n_beams: int = 84, range_m: float = 3.0) -> LidarStatic:
    """The report's lidar: full circle, ``range_m`` range (report: 3 m), 10 m beyond, rounded
    to 0.1 m."""
    return LidarStatic(n_beams=n_beams, max_range_m=range_m, out_of_range=10.0, round_m=0.1)


# modes that scan the lidar without the camera (HomingTask builds its own lidar for them)
LIDAR_MODES = ("lidar", "lidar_pose")


@dataclasses.dataclass(frozen=True)
class ObservationMode:
    """A homing observation mode.

    Attributes:
        sense: ``sense(task, key, model, data, task_state, hyper) -> Sensed``: the observation
            and the ``HomingReadings`` the judge needs (``in_sight``, ``lidar_m``).
        spec: ``spec(static: HomingStatic) -> ObsSpec``.
        renders: the mode renders the camera (``task.observer`` is built for it).
        target_mark: how its camera marks target pixels (``CameraStatic.target_mark``:
            ``"colour"``, or the PRIVILEGED ``"identity_privileged"``).
    """

    sense: Any
    spec: Any
    renders: bool = False
    target_mark: str = "colour"


OBSERVATIONS = Registry("observation")
"""Homing observation modes (static ``obs``); add yours with :func:`register_observation`."""


def register_observation(
    name: str,
    sense: Any,
    spec: Any,
    *,
    renders: bool = False,
    replace: bool = False,
    target_mark: str = "colour",
) -> ObservationMode:
    """Register a homing observation mode (see :class:`ObservationMode`).

    Raises:
        ValueError: ``name`` is taken and ``replace`` is False.
    """
    mode = ObservationMode(sense, spec, renders, target_mark)
    return OBSERVATIONS.register(name, mode, replace=replace)


register_observation("state", _sense_state, lambda s: ObsSpec(shape=(5,), dtype=jnp.float32))
register_observation(
    "lidar", _sense_lidar, lambda s: ObsSpec(shape=(s.image_px + 5,), dtype=jnp.float32)
)
register_observation(
    "lidar_pose", _sense_lidar_pose, lambda s: ObsSpec(shape=(s.image_px + 9,), dtype=jnp.float32)
)
_frame_spec = lambda s: ObsSpec(shape=(s.image_px + 1, s.image_px), dtype=jnp.uint8)  # noqa: E731
register_observation("camera_lidar", _sense_camera_lidar, _frame_spec, renders=True)
register_observation(  # PRIVILEGED: target pixels from the target geom's identity
    "camera_lidar_idmask_privileged",
    _sense_camera_lidar,
    _frame_spec,
    renders=True,
    target_mark="identity_privileged",
)
