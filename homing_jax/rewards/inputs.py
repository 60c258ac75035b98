"""What a reward function may look at: one flat, documented pytree per transition."""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

Array = jax.Array


@struct.dataclass
class RewardInputs:
    """Everything a reward system sees about one transition (one robot, unbatched).

    The sensor fields (``in_sight``, ``lidar``) are read from the same camera render and lidar
    scan as the observation of the state the move reached (the task senses each state once),
    so a reward costs no rendering of its own.

    Attributes:
        pose: ``[x_m, y_m, yaw_rad]`` of the robot after the move.
        velocity: ``[v_m_s, w_rad_s]`` body speeds after the move.
        target_xy: ``[x_m, y_m]`` of the target.
        target_distance_m: distance from the robot centre to the target centre after the move.
        prev_target_distance_m: the same before the move.
        target_bearing_rad: angle of the target relative to the heading, in (-pi, pi].
        in_sight: the target is visible (camera target mask non-empty when the task renders
            a camera; otherwise inside the camera's horizontal field of view).
        lidar: lidar ranges in m after the move, ``[n_beams]`` (beam 0 straight ahead,
            counter-clockwise); empty when the task has no lidar.
        collision: the bumper touched an obstacle during the move.
        reached: the robot came within the target radius (the success condition).
        step: index of the move in the episode (0 for the first move).
        action: the discrete action taken.
    """

    pose: Array
    velocity: Array
    target_xy: Array
    target_distance_m: Array
    prev_target_distance_m: Array
    target_bearing_rad: Array
    in_sight: Array
    lidar: Array
    collision: Array
    reached: Array
    step: Array
    action: Array


@struct.dataclass
class RewardHyper:
    """Traced reward weights.

    Attributes:
        found: reward for reaching the target (terminal).
        collision: reward for a collision (terminal).
        step: the per-move reward of the simple system (and 'other' states elsewhere).
        max_distance_m / max_angle_rad: the dynamic system maps distance and |bearing| to
            [-1, 0] by dividing by these (report: 5 m and 180 degrees), clipped.
        distance_weight: share of the distance term in the dynamic reward (angle gets the rest).
        in_sight_scale: the in-sight part of maximising-distance is mapped to
            [-in_sight_scale, 0] (report: 0.5).
        free_ahead: reward when the front beam is the longest lidar range (report: -0.75).
    """

    found: float | Array = 100.0
    collision: float | Array = -100.0
    step: float | Array = -1.0
    max_distance_m: float | Array = 5.0
    max_angle_rad: float | Array = jnp.pi
    distance_weight: float | Array = 0.5
    in_sight_scale: float | Array = 0.5
    free_ahead: float | Array = -0.75
