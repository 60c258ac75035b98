"""Differential drive: (v, w) commands to wheel servos, substepped MJX physics, cheap pose reads.

Written for one robot (one ``mjx.Data``); batch with ``jax.vmap``.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
from flax import struct
from mujoco import mjx

from homing_jax.sim.carry import batched_like
from homing_jax.sim.scene import SceneInfo
from homing_jax.sim.tracing import replayed

# MJX's physics step and forward kinematics, each traced once per process for a model structure
# and data shapes and replayed in every later program (sim/tracing.py): the same equations
physics_step = replayed(mjx.step)
kinematics = replayed(mjx.kinematics)

Array = jax.Array


@dataclasses.dataclass(frozen=True)
class DriveStatic:
    """Static drive config (changes the program).

    Attributes:
        substeps: physics steps per agent action (the control period is
            ``substeps * model.opt.timestep``).
    """

    substeps: int = 25

    def __post_init__(self):
        if self.substeps < 1:
            raise ValueError(f"DriveStatic.substeps must be >= 1, got {self.substeps}")


@struct.dataclass
class DriveHyper:
    """Traced drive parameters.

    Attributes:
        noise_v: relative std of the multiplicative noise on the commanded linear speed.
        noise_w: relative std of the multiplicative noise on the commanded angular speed
            (the DSOM paper's Khepera turns are noisy).
    """

    noise_v: float | Array = 0.0
    noise_w: float | Array = 0.0


def wheel_speeds(v: Array, w: Array, info: SceneInfo) -> tuple[Array, Array]:
    """Wheel angular speeds (rad/s) that realise body speeds ``v`` (m/s) and ``w`` (rad/s)."""
    half = 0.5 * info.track_m
    return (v - w * half) / info.wheel_radius_m, (v + w * half) / info.wheel_radius_m


def pose(data: mjx.Data, info: SceneInfo) -> Array:
    """Robot pose ``[x_m, y_m, yaw_rad]`` read from the free joint's qpos (no kinematics)."""
    q = data.qpos[info.qpos_adr : info.qpos_adr + 7]
    w, x, y, z = q[3], q[4], q[5], q[6]
    yaw = jnp.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return jnp.stack([q[0], q[1], yaw])


def body_velocity(data: mjx.Data, info: SceneInfo) -> Array:
    """``[v_forward_m_s, w_rad_s]`` of the robot from qvel (free joint: world linear vel)."""
    yaw = pose(data, info)[2]
    vx, vy = data.qvel[info.qvel_adr], data.qvel[info.qvel_adr + 1]
    v = jnp.cos(yaw) * vx + jnp.sin(yaw) * vy
    return jnp.stack([v, data.qvel[info.qvel_adr + 5]])


def set_pose(
    data: mjx.Data, info: SceneInfo, x: Array, y: Array, yaw: Array, z0: Array
) -> mjx.Data:
    """Place the robot at (x, y, yaw) at rest; ``z0`` is the free joint's resting height."""
    a = info.qpos_adr
    quat = jnp.stack([jnp.cos(0.5 * yaw), 0.0 * yaw, 0.0 * yaw, jnp.sin(0.5 * yaw)])
    qpos = data.qpos.at[a : a + 3].set(jnp.stack([x, y, z0])).at[a + 3 : a + 7].set(quat)
    qvel = jnp.zeros_like(data.qvel)
    return data.replace(qpos=qpos, qvel=qvel, ctrl=jnp.zeros_like(data.ctrl))


def bumper_contact(model: mjx.Model, data: mjx.Data, info: SceneInfo) -> Array:
    """True when the bumper touches (penetrates) an obstacle in ``data``'s contacts.

    The contact list has a fixed size in MJX; pairs that are apart carry a positive ``dist``.
    """
    c = data._impl.contact
    if c.dist.shape[0] == 0:
        return jnp.array(False)
    hit = (c.geom[:, 0] == info.bumper_geom) | (c.geom[:, 1] == info.bumper_geom)
    return jnp.any(hit & (c.dist < 0.0))


def drive(
    key: Array,
    model: mjx.Model,
    data: mjx.Data,
    v: Array,
    w: Array,
    info: SceneInfo,
    static: DriveStatic,
    hyper: DriveHyper,
    settle_substeps: int = 0,
) -> tuple[mjx.Data, Array]:
    """Hold the command (v, w) for one control period of ``static.substeps`` physics steps.

    ``settle_substeps`` more steps with the wheels commanded to zero follow in the same loop (the
    facing task's turn, then rest): one copy of the physics step in the program, not two.

    Args:
        key: PRNG key for actuation noise.
        model: the MJX model (an argument, so per-env layouts and randomisation vmap).
        data: the robot's MJX data.
        v: commanded linear speed (m/s); w: commanded angular speed (rad/s).
        info: scene ids.
        static: substeps.
        hyper: noise levels.

    Returns:
        ``(data, collided)``: the new data and whether the bumper touched an obstacle during
        any substep.
    """
    kv, kw = jax.random.split(key)
    v = v * (1.0 + hyper.noise_v * jax.random.normal(kv))
    w = w * (1.0 + hyper.noise_w * jax.random.normal(kw))
    wl, wr = wheel_speeds(v, w, info)
    ctrl = data.ctrl.at[info.actuators[0]].set(wl).at[info.actuators[1]].set(wr)
    data = data.replace(ctrl=ctrl)
    if settle_substeps:
        rest = ctrl.at[info.actuators[0]].set(0.0).at[info.actuators[1]].set(0.0)

    def physics_substep(carry, i):
        d, hit = carry
        if settle_substeps:  # the command drops to zero after the control period
            d = d.replace(ctrl=jnp.where(i < static.substeps, ctrl, rest))
        d = physics_step(model, d)
        return (d, hit | bumper_contact(model, d, info)), None

    n = static.substeps + int(settle_substeps)
    xs = jnp.arange(n) if settle_substeps else None
    # batched from the start under vmap (sim/carry.py): one batching pass of the MJX step, not
    # one per carry leaf that a step turns batched (the flag; the fields of a data fresh from
    # a reset)
    init = batched_like((data, jnp.array(False)), v)
    (data, hit), _ = jax.lax.scan(physics_substep, init, xs, length=n)
    return data, hit
