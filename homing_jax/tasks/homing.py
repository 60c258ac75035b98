"""The report's homing task (001): drive to a green target hidden somewhere in a room.

Robot and target spawn at two distinct ``spawn_*`` sites of the scene (read from the traced
``model.site_pos``, so per-env layouts bring their own), the robot with a random yaw. Reaching
the target (centre distance below ``hyper.target_radius_m``) is terminal (+100), a collision is
terminal (-100), ``static.max_steps`` moves truncate (60 in room8, 100 in room10_partitions).
The reward system is a registered name (see ``homing_jax.rewards``).

Observation modes (static ``obs``):
  * ``"state"``: privileged float vector ``[d/10, cos b, sin b, v, w]`` (distance and bearing of
    the target, body speeds): cheap, for tests and for checking the learners.
  * ``"lidar"``: float ``[n_beams + 5]``: the report's 84-beam lidar (full circle, 3.5 m range,
    10 m beyond, 0.1 m rounding) divided by 10, then the ``state`` vector (a lidar alone cannot
    see the green target): the MLP head's input.
  * ``"lidar_pose"``: float ``[n_beams + 9]``: the ``lidar`` vector, then the robot's odometry
    pose ``[x/5, y/5, cos yaw, sin yaw]`` (world frame, metres, read from the MJX free joint:
    exact, drift-free odometry). A TurtleBot3 has wheel odometry, so this is privileged like the
    ``state`` vector. With it an MLP can tell *where* in a fixed room it is and learn routes
    around partitions, which a reactive lidar + target policy cannot (same state, different
    side of a wall). Only meaningful in the frame of the training room: other scenes put their
    origin elsewhere.
  * ``"camera_lidar"``: the report's uint8 85x84 frame from ``sensors.observation`` (grey image,
    target pixels 255, lidar row in 0.1 m units) with the lidar row moved to **row 0 (top)**:
    the Nature CNN's first conv (8x8, stride 4, VALID) covers rows 0..83 of 85 rows, so a
    bottom lidar row would never be seen; at the top it is, and the dropped bottom image row is
    floor right in front of the robot. Target pixels are found by **colour** as in the report
    (``sensors/target_colour.py``: green distractors are marked too). ``image_px`` shrinks it.
  * ``"camera_lidar_idmask_privileged"``: PRIVILEGED: target pixels marked from the target
    geom's identity (simulator state no camera has), for comparison only.

With a rendering mode ``in_sight`` is "the camera's target mask is non-empty" (else the field
of view check), and ``RewardInputs.lidar`` carries the lidar ranges in metres (empty in
``state``). Camera and lidar run once per state: :meth:`HomingTask.sense` returns the frame
together with those readings (:class:`HomingReadings`) and the judge builds ``RewardInputs``
from them, so no sensor is rendered a second time for the reward (nothing relies on XLA
merging duplicate renders). With the default ``next_step`` autoreset (``tasks/core.py``) a
call renders once; ``same_step`` renders the fresh spawn of an ended episode as well.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from flax import struct
from mujoco import mjx

from homing_jax.rewards import RewardHyper, RewardInputs, checked_reward, get_reward
from homing_jax.rewards.registry import reward_hyper, unread_reward_fields
from homing_jax.sensors.camera import CameraStatic
from homing_jax.sensors.lidar import make_lidar
from homing_jax.sensors.observation import DqnObsStatic, make_dqn_observer
from homing_jax.sim import robot
from homing_jax.sim.robot import DriveHyper, kinematics
from homing_jax.sim.scene import Scene, load_scene
from homing_jax.tasks import layouts as lay
from homing_jax.tasks.actions import action_names, get_action_set
from homing_jax.tasks.core import RobotTask, RobotTaskStatic, Sensed, tree_where
from homing_jax.tasks.homing_eval import HomingEvaluator, make_evaluator
from homing_jax.tasks.homing_obs import (  # noqa: F401  (the modes' public names, re-exported)
    LIDAR_MODES,
    OBSERVATIONS,
    HomingReadings,
    ObservationMode,
    register_observation,
    report_lidar,
    target_geometry,
)

Array = jax.Array

TARGET_GREEN = (0.1, 0.85, 0.1)
"""The scenes' target colour (material ``target_green`` of ``envs_mjcf/common.xml``): the fixed
colour the homing camera marks by default."""
COLLISION_RESETS = ("initial", "new")


@dataclasses.dataclass(frozen=True)
class HomingStatic(RobotTaskStatic):
    """Static config of the homing task.

    Attributes:
        scene: scene name or MJCF path.
        action_set: name in ``tasks.actions.ACTION_SETS``.
        reward: registered reward system name.
        obs: observation mode (see module docstring).
        fov_deg: horizontal field of view of the camera, and of ``in_sight`` in the
            ``state`` mode (the Pi camera v2's 62.2 deg).
        vfov_deg: vertical field of view of the camera. The report resized the Pi camera's
            640x480 image (48.8 deg vertical) to 84x84, which keeps 48.8 deg (the default);
            ``None`` (or "square") renders square pixels (62.2 deg vertical at 84x84).
        image_px: camera width = height = lidar beams of the rendering modes (report: 84).
        target_rgb: the colour the camera marks as target (the report compared pixels with
            "the colour of the target", a fixed green: the scenes' ``target_green``);
            ``None`` (or "geom") reads the target geom's own colour at every render (the camera
            then follows the target geom when it is recoloured).
        lidar_range_m: the lidar's valid range ("up to 3m away in the simulation", report
            2.1.2.2); beams beyond read 10 m.
        collision_reset: after an episode that ended in a collision, ``"initial"`` starts
            the next episode from the same robot pose and target as the one that collided
            ("Upon colliding the robot is reset to its initial position", report 2.1.3);
            ``"new"`` draws a new start and target, as after any other episode end.
    """

    scene: str = "room8"
    action_set: str = "steer5"
    reward: str = "max_distance"
    obs: str = "state"
    fov_deg: float = 62.2
    vfov_deg: float | None = 48.8
    image_px: int = 84
    target_rgb: tuple[float, float, float] | None = TARGET_GREEN
    lidar_range_m: float = 3.0
    collision_reset: str = "initial"

    def __post_init__(self):
        super().__post_init__()
        get_action_set(self.action_set)
        get_reward(self.reward)
        if self.collision_reset not in COLLISION_RESETS:
            raise ValueError(
                f"collision_reset must be one of {COLLISION_RESETS}, got {self.collision_reset!r}"
            )
        if self.vfov_deg == "square":  # the name of None
            object.__setattr__(self, "vfov_deg", None)
        elif isinstance(self.vfov_deg, str):
            raise ValueError(f"vfov_deg must be a number or 'square', got {self.vfov_deg!r}")
        if self.target_rgb == "geom":  # the name of None
            object.__setattr__(self, "target_rgb", None)
        elif self.target_rgb is not None:  # TOML gives a list: keep the config hashable
            if isinstance(self.target_rgb, str) or len(self.target_rgb) != 3:
                raise ValueError(
                    f"target_rgb must be 3 values in [0, 1] or 'geom', got {self.target_rgb!r}"
                )
            object.__setattr__(self, "target_rgb", tuple(float(c) for c in self.target_rgb))
        if self.obs not in OBSERVATIONS:
            known = ", ".join(OBSERVATIONS.names())
            raise KeyError(f"unknown obs mode '{self.obs}'; known: {known}")


@struct.dataclass
class HomingHyper:
    """Traced parameters of the homing task.

    Attributes:
        speed_m_s: linear speed of the actions (report: 0.3; 0.15 available).
        target_radius_m: success distance between robot and target centres.
        drive: actuation noise.
        reward: the reward's weights: :class:`RewardHyper` (the report's systems) or the class
            a registered reward declared (``register_reward(name, hyper=...)``);
            :meth:`HomingTask.default_hyper` puts the task's reward's own there.
    """

    speed_m_s: float | Array = 0.3
    target_radius_m: float | Array = 0.5
    drive: DriveHyper = DriveHyper()
    reward: Any = RewardHyper()


@struct.dataclass
class HomingState:
    """Task state: the target position, the distance before the last move, the episode's start
    pose ``[x, y, yaw]`` and whether the last move collided (``collision_reset="initial"``
    restarts from that pose after a collision)."""

    target_xy: Array
    prev_distance_m: Array
    start_pose: Array
    collided: Array


class HomingTask(RobotTask):
    """MJX homing env. Build with :func:`make_homing` or ``HomingTask(scene, static)``."""

    capabilities = frozenset({"scene", "evaluator", "layouts", "inert_hyper"})

    def __init__(self, scene: Scene, static: HomingStatic):
        if scene.info.spawn_xy.shape[0] < 2:
            raise ValueError(f"{scene.info.path}: homing needs >= 2 spawn sites")
        super().__init__(scene, static)
        self.actions = jnp.asarray(get_action_set(static.action_set), jnp.float32)
        self.action_names = action_names(static.action_set)  # labels (episode videos)
        self.num_actions = int(self.actions.shape[0])
        self.reward_fn = checked_reward(static.reward)  # output checked once, when traced
        mode = OBSERVATIONS.get(static.obs)
        self._sense_fn, self.renders = mode.sense, mode.renders
        self.obs_spec = mode.spec(static)
        self._spawns = jnp.asarray(scene.info.spawn_xy)
        # spawn points are read from the traced model's spawn sites (site_pos), so per-env
        # layouts (tasks/layouts.py) bring their own; same values as _spawns by default
        self._spawn_sites = np.asarray(
            [
                mujoco.mj_name2id(scene.mj_model, mujoco.mjtObj.mjOBJ_SITE, n)
                for n in scene.info.spawn_names
            ],
            np.int32,
        )
        px = static.image_px
        lidar = report_lidar(px, static.lidar_range_m)
        self.lidar = make_lidar(scene, lidar) if static.obs in LIDAR_MODES else None
        self.observer = None
        if self.renders:
            cam = CameraStatic(
                width=px,
                height=px,
                hfov_deg=static.fov_deg,
                vfov_deg=static.vfov_deg,
                target_mark=mode.target_mark,
                target_rgb=static.target_rgb,
            )
            self.observer = make_dqn_observer(scene, DqnObsStatic(camera=cam, lidar=lidar))
            self.camera, self.lidar = self.observer.camera, self.observer.lidar

    def default_hyper(self) -> HomingHyper:
        """The report's values, with the task's reward's own weights (``reward_hyper``)."""
        return HomingHyper(reward=reward_hyper(self.static.reward)())

    def inert_hyper(self, hyper: Any = None) -> dict[str, str]:
        """The reward weights this task's reward never reads (contract: ``inert_hyper``)."""
        weights = reward_hyper(self.static.reward)
        out = unread_reward_fields(self.static.reward, weights, self.lidar is not None)
        return {f"reward.{f}": why.replace("{obs}", self.static.obs) for f, why in out.items()}

    def command(self, action, hyper):
        a = self.actions[action]
        return a[0] * hyper.speed_m_s, a[1]

    def spawn(self, key, hyper, model, data):
        k_i, k_j, k_yaw = jax.random.split(key, 3)
        spawns = model.site_pos[self._spawn_sites, :2]
        n = spawns.shape[0]
        i = jax.random.randint(k_i, (), 0, n)
        # a distinct target site: shift by 1..n-1
        j = (i + jax.random.randint(k_j, (), 1, n)) % n
        yaw = jax.random.uniform(k_yaw, (), minval=-jnp.pi, maxval=jnp.pi)
        xy, txy = spawns[i], spawns[j]
        data = robot.set_pose(data, self.info, xy[0], xy[1], yaw, jnp.float32(0.0))
        mocap = data.mocap_pos.at[self.info.target_mocap].set(jnp.stack([txy[0], txy[1], 0.0]))
        data = data.replace(mocap_pos=mocap)
        return data, self._start(xy, yaw, txy)

    def _start(self, xy: Array, yaw: Array, txy: Array) -> HomingState:
        return HomingState(
            target_xy=txy,
            prev_distance_m=jnp.linalg.norm(txy - xy),
            start_pose=jnp.stack([xy[0], xy[1], yaw]),
            collided=jnp.bool_(False),
        )

    def place(self, data: mjx.Data, start_pose: Array, target_xy: Array):
        """``(data, task_state)`` of an episode that starts at ``start_pose`` ``[x, y, yaw]``
        with the target at ``target_xy`` (before kinematics)."""
        x, y, yaw = start_pose[0], start_pose[1], start_pose[2]
        data = robot.set_pose(data, self.info, x, y, yaw, jnp.float32(0.0))
        t3 = jnp.stack([target_xy[0], target_xy[1], 0.0])
        data = data.replace(mocap_pos=data.mocap_pos.at[self.info.target_mocap].set(t3))
        return data, self._start(start_pose[:2], yaw, target_xy)

    def next_spawn(self, key, hyper, model, ended: HomingState):
        """A fresh spawn, or, with ``collision_reset="initial"`` after an episode that ended in
        a collision, the start pose and target of that episode again (report 2.1.3). Both
        are placed and one is chosen before the one kinematics pass (under ``vmap`` both sides
        of a choice run)."""
        if self.static.collision_reset == "new":
            return self._fresh(key, hyper, model)
        fresh, task0 = self.spawn(key, hyper, model, self._data0)
        again, task1 = self.place(self._data0, ended.start_pose, ended.target_xy)
        retry = ended.collided
        data = tree_where(retry, again, fresh)
        return kinematics(model, data), tree_where(retry, task1, task0)

    def sense(self, key, model, data, task_state, hyper) -> Sensed:
        """The observation of ``data`` and its :class:`HomingReadings`, one render each."""
        return self._sense_fn(self, key, model, data, task_state, hyper)

    def reward_inputs(
        self, state, data, task, action, collided, readings: HomingReadings, hyper
    ) -> RewardInputs:
        """Assemble :class:`RewardInputs` for the move that produced ``data`` (``readings``:
        what :meth:`sense` returned for it)."""
        dist, bearing = target_geometry(data, task, self.info)
        return RewardInputs(
            pose=robot.pose(data, self.info),
            velocity=robot.body_velocity(data, self.info),
            target_xy=task.target_xy,
            target_distance_m=dist,
            prev_target_distance_m=task.prev_distance_m,
            target_bearing_rad=bearing,
            in_sight=readings.in_sight,
            lidar=readings.lidar_m,
            collision=collided,
            reached=dist < hyper.target_radius_m,
            step=state.step,
            action=action,
        )

    # -- evaluation and per-robot layouts (used by the generic trainer) -----------------------

    def evaluator(self, n_episodes: int = 100) -> HomingEvaluator:
        """The report's test: ``n_episodes`` greedy episodes, success, collisions and SPL."""
        return HomingEvaluator(make_evaluator(self, n_episodes))

    def layout_base_model(self, layouts: lay.LayoutStatic) -> mjx.Model:
        """The scene's model prepared for per-robot layouts (``tasks/layouts.py``)."""
        return lay.layout_model(self.scene, layouts)

    def sample_layouts(self, key: Array, layouts: lay.LayoutStatic, n: int) -> lay.LayoutFields:
        """``n`` procedural layouts of the scene."""
        return lay.sample_layouts(key, self.scene, layouts, n)

    def renew_layouts(
        self,
        key: Array,
        layouts: lay.LayoutStatic,
        layout: lay.LayoutFields,
        ended: Array,
        pool: int = 0,
    ) -> lay.LayoutFields:
        """``layout`` with fresh layouts for the robots whose episode ended on this call
        (``tasks.layouts.resample_ended``); the next (reset) call spawns them in the new room,
        so this needs the ``next_step`` autoreset."""
        if self.static.autoreset != "next_step":
            raise ValueError("renewing layouts per episode needs autoreset='next_step'")
        if self.static.collision_reset == "initial":
            raise ValueError(
                "resample_layouts gives every episode a new room, so the robot cannot be reset "
                "to its initial position after a collision: set collision_reset='new'"
            )
        sample = lambda k, n: self.sample_layouts(k, layouts, n)  # noqa: E731
        return lay.resample_ended(key, layout, ended, sample, pool)

    def layout_models(self, model: mjx.Model, layout: lay.LayoutFields) -> tuple[Any, Any]:
        """``(batched model, in_axes)`` of one layout per robot."""
        batched = lay.apply_layout(model, layout)
        return batched, lay.model_axes(batched)

    def judge(self, state, data, task, action, collided, sensed, hyper, model):
        x = self.reward_inputs(state, data, task, action, collided, sensed.readings, hyper)
        reward, terms = self.reward_fn(x, hyper.reward)
        terminated = x.reached | x.collision
        metrics = {f"reward/{k}": v for k, v in terms.items()}
        metrics["success"] = x.reached.astype(jnp.float32)
        metrics["target_distance_m"] = x.target_distance_m
        task = task.replace(prev_distance_m=x.target_distance_m, collided=x.collision & ~x.reached)
        return task, reward, terminated, metrics


def make_homing(scene: str = "room8", contact: str = "pairs", **static_kwargs) -> HomingTask:
    """Build a :class:`HomingTask` for ``scene`` (other :class:`HomingStatic` fields as kwargs)."""
    static = HomingStatic(scene=scene, **static_kwargs)
    return HomingTask(load_scene(scene, contact=contact), static)
