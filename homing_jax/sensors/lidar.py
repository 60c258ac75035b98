"""2-D laser scanner by ray casting (TurtleBot3 LDS-01 like).

``n_beams`` horizontal beams leave the robot's ``lidar`` site. Beam angles are measured from the
robot's heading, counter-clockwise positive (ROS ``LaserScan`` order): for a full circle beam
``j`` points at ``center_deg + j * 360 / n_beams`` (beam 0 straight ahead for the default
``center_deg=0``); a partial arc spreads the beams evenly from ``center - arc/2`` (right) to
``center + arc/2`` (left), both ends included.

A range is the distance (m) from the site to the first surface along the beam. Beams that hit
nothing within ``max_range_m`` (3.5 m, the LDS-01's), or nearer than ``min_range_m``, read
``out_of_range`` (the report uses 10). Optional Gaussian noise (traced std, ``LidarHyper``) is
added before that test, optional rounding (e.g. 0.1 m, the report's) after it; out-of-range
beams are never rounded or noised. ``level=True`` keeps the beams horizontal whatever the
robot's small tilt (the fast column caster); ``level=False`` tilts them with the site.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct
from mujoco import mjx

from homing_jax.sensors._grid import cast_grid
from homing_jax.sensors._grid_shading import cast_grid_payload
from homing_jax.sensors.camera import sensor_frame
from homing_jax.sensors.raycast import CasterSpec, Hits, cast_rays, make_caster_spec
from homing_jax.sim.scene import Scene

Array = jax.Array


@dataclasses.dataclass(frozen=True)
class LidarStatic:
    """Static lidar config.

    Attributes:
        n_beams: number of beams.
        arc_deg: angular span (360: full circle).
        center_deg: direction of the arc's centre (full circle: of beam 0), CCW from heading.
        max_range_m / min_range_m: valid range.
        out_of_range: value of beams without a valid return.
        round_m: round valid ranges to this step (``None``: no rounding).
        level: horizontal beams (see module docstring).
    """

    n_beams: int = 360
    arc_deg: float = 360.0
    center_deg: float = 0.0
    max_range_m: float = 3.5
    min_range_m: float = 0.0
    out_of_range: float = 10.0
    round_m: float | None = None
    level: bool = True

    def __post_init__(self):
        if self.n_beams < 1:
            raise ValueError(f"n_beams must be >= 1, got {self.n_beams}")
        if not 0.0 < self.arc_deg <= 360.0:
            raise ValueError(f"arc_deg must be in (0, 360], got {self.arc_deg}")
        if not 0.0 <= self.min_range_m < self.max_range_m:
            raise ValueError("need 0 <= min_range_m < max_range_m")
        if self.round_m is not None and self.round_m <= 0:
            raise ValueError(f"round_m must be positive or None, got {self.round_m}")


@struct.dataclass
class LidarHyper:
    """Traced lidar parameters.

    Attributes:
        noise_std_m: std of the Gaussian range noise (used only when a key is given).
    """

    noise_std_m: float | Array = 0.0


@dataclasses.dataclass(frozen=True)
class Lidar:
    """A lidar bound to a scene (hashable): static config, seen geoms, site id."""

    static: LidarStatic
    spec: CasterSpec
    site: int


def make_lidar(
    scene: Scene,
    static: LidarStatic | None = None,
    group_mask: Sequence[bool] | None = None,
    column_reduce: str = "auto",
) -> Lidar:
    """Bind a lidar to a scene's robot (its own geoms are never seen)."""
    spec = make_caster_spec(
        scene.mj_model, scene.info.robot_geoms, group_mask, column_reduce=column_reduce
    )
    return Lidar(static=static or LidarStatic(), spec=spec, site=scene.info.lidar_site)


def beam_angles(static: LidarStatic) -> np.ndarray:
    """Beam angles (rad, CCW from the heading), [n_beams]."""
    n, c = static.n_beams, math.radians(static.center_deg)
    if static.arc_deg >= 360.0:
        return (c + 2.0 * np.pi * np.arange(n) / n).astype(np.float32)
    half = 0.5 * math.radians(static.arc_deg)
    return (c + np.linspace(-half, half, n) if n > 1 else np.array([c])).astype(np.float32)


def cast_lidar(lidar: Lidar, model: mjx.Model, data: mjx.Data) -> tuple[Array, Hits]:
    """Raw beam hits: ``(origin [3], Hits [n_beams])``; ``dist`` in metres."""
    if lidar.static.level:
        o, hdir = _level_beams(lidar, data)
        h = cast_grid(lidar.spec, model, data, o, hdir, jnp.zeros((1,), jnp.float32))
        return o, jax.tree.map(lambda x: x[0], h)
    a = beam_angles(lidar.static)
    o, fwd, left, _ = sensor_frame(data, lidar.site, False)
    return o, cast_rays(
        lidar.spec, model, data, o, np.cos(a)[:, None] * fwd + np.sin(a)[:, None] * left
    )


def _level_beams(lidar: Lidar, data: mjx.Data) -> tuple[Array, Array]:
    """Origin [3] and horizontal beam directions [n_beams, 2] of a level lidar."""
    a = beam_angles(lidar.static)
    o, fwd, left, _ = sensor_frame(data, lidar.site, True)
    return o, np.cos(a)[:, None] * fwd[None, :2] + np.sin(a)[:, None] * left[None, :2]


def scan(
    lidar: Lidar,
    model: mjx.Model,
    data: mjx.Data,
    key: Array | None = None,
    hyper: LidarHyper | None = None,
) -> Array:
    """Ranges of one robot's lidar, float32 [n_beams] (vmap over envs).

    Args:
        lidar: the bound lidar.
        model: MJX model; data: MJX data after kinematics.
        key: PRNG key for range noise; ``None`` means noise-free.
        hyper: noise level (default none).

    Returns:
        Ranges in metres, ``out_of_range`` where there is no valid return. Never NaN.
    """
    st = lidar.static
    if st.level:  # distances only: one float minimum per beam (payload-free keys are exact)
        o, hdir = _level_beams(lidar, data)
        dist, _, hit = cast_grid_payload(
            lidar.spec, model, data, o, hdir, jnp.zeros((1,), jnp.float32)
        )
        r, found = dist[0], hit[0]
    else:
        _, h = cast_lidar(lidar, model, data)
        r, found = h.dist, h.geom >= 0
    if key is not None:
        std = (hyper or LidarHyper()).noise_std_m
        r = r + std * jax.random.normal(key, r.shape, r.dtype)
    valid = found & (r <= st.max_range_m) & (r >= st.min_range_m)
    r = jnp.maximum(r, 0.0)
    if st.round_m is not None:
        r = jnp.round(r / st.round_m) * st.round_m
    return jnp.where(valid, r, jnp.float32(st.out_of_range))
