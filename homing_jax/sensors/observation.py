"""The DQN report's observation: an 84x84 grey image plus a lidar row, as one uint8 frame.

Frame layout, uint8 ``[H + 1, W]`` (85x84 by default), small enough for a replay buffer:

* rows ``0..H-1``: the camera's grey image. With ``mark_target=True`` (the report's encoding)
  grey ``g`` in [0, 1] is stored as ``round(254 g)`` and target pixels as 255, so the mark is
  unambiguous (target pixels are those of the target's colour, as in the report: see
  :mod:`~homing_jax.sensors.target_colour`; the camera's ``target_mark``); with
  ``mark_target=False`` (plain) it is ``round(255 g)`` and targets are not marked.
* row ``H``: the lidar. Column ``j`` holds beam ``j`` -- beam 0 straight ahead, then
  counter-clockwise in steps of ``360 / W`` degrees (ROS ``LaserScan`` order), so the 84 beams
  cover the full circle. A value is the range in units of ``lidar_unit_m`` (0.1 m: 35 = 3.5 m);
  beams without a return read ``out_of_range / lidar_unit_m`` (10 m -> 100).

:func:`decode_frame` turns a frame back into the report's float input (grey in [0, 1], target
255, lidar metres). :func:`stack_reset` / :func:`stack_push` keep the last ``n`` frames as
``[H + 1, W, n]`` (channels last, newest last) for the network.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
from mujoco import mjx

from homing_jax.sensors.camera import (
    Camera,
    CameraStatic,
    encode_grey,
    make_camera,
    render_grey_u8,
)
from homing_jax.sensors.lidar import Lidar, LidarHyper, LidarStatic, make_lidar, scan
from homing_jax.sim.scene import Scene

Array = jax.Array


def _report_lidar() -> LidarStatic:
    return LidarStatic(n_beams=84, out_of_range=10.0, round_m=0.1)


@dataclasses.dataclass(frozen=True)
class DqnObsStatic:
    """Static config of the DQN observation.

    Attributes:
        camera: camera config (84x84 by default).
        lidar: lidar config; ``n_beams`` must equal the image width (84 beams, full circle,
            3.5 m range, 10 beyond, rounded to 0.1 m by default).
        mark_target: the report's 255 target encoding (else plain grey).
        lidar_unit_m: metres per uint8 unit of the lidar row.
    """

    camera: CameraStatic = dataclasses.field(default_factory=CameraStatic)
    lidar: LidarStatic = dataclasses.field(default_factory=_report_lidar)
    mark_target: bool = True
    lidar_unit_m: float = 0.1

    def __post_init__(self):
        if self.lidar.n_beams != self.camera.width:
            raise ValueError(
                f"the lidar row needs one beam per image column: n_beams={self.lidar.n_beams}, "
                f"width={self.camera.width}"
            )
        top = max(self.lidar.out_of_range, self.lidar.max_range_m) / self.lidar_unit_m
        if top > 255.0 + 1e-6:
            raise ValueError(f"lidar values up to {top:.0f} units do not fit uint8")

    @property
    def frame_shape(self) -> tuple[int, int]:
        """``(H + 1, W)``."""
        return self.camera.height + 1, self.camera.width


@dataclasses.dataclass(frozen=True)
class DqnObserver:
    """Camera and lidar bound to a scene, with the frame config (hashable)."""

    static: DqnObsStatic
    camera: Camera
    lidar: Lidar


def make_dqn_observer(
    scene: Scene, static: DqnObsStatic | None = None, column_reduce: str = "auto"
) -> DqnObserver:
    """Bind the report's sensors to a scene (host side, once); see ``CasterSpec`` for
    ``column_reduce``."""
    st = static or DqnObsStatic()
    return DqnObserver(
        st,
        make_camera(scene, st.camera, column_reduce=column_reduce),
        make_lidar(scene, st.lidar, column_reduce=column_reduce),
    )


def encode_frame(grey: Array, target: Array, ranges_m: Array, static: DqnObsStatic) -> Array:
    """Pack grey [H, W] in [0, 1], target mask [H, W] and ranges [W] (m) into uint8 [H+1, W]."""
    img = encode_grey(grey, target, static.mark_target)
    return jnp.concatenate([img, _lidar_row(ranges_m, static)], axis=0)


def _lidar_row(ranges_m: Array, static: DqnObsStatic) -> Array:
    """The frame's lidar row, uint8 [1, W] (units of ``lidar_unit_m``)."""
    row = jnp.clip(jnp.round(ranges_m / static.lidar_unit_m), 0.0, 255.0)
    return row.astype(jnp.uint8)[None, :]


def decode_frame(frame: Array, static: DqnObsStatic) -> Array:
    """uint8 frame(s) ``[..., H+1, W]`` -> the report's float32 values (grey, 255, metres)."""
    f = frame.astype(jnp.float32)
    img, row = f[..., :-1, :], f[..., -1:, :]
    if static.mark_target:
        img = jnp.where(img == 255.0, 255.0, img / 254.0)
    else:
        img = img / 255.0
    return jnp.concatenate([img, row * static.lidar_unit_m], axis=-2)


def observe(
    obs: DqnObserver,
    model: mjx.Model,
    data: mjx.Data,
    key: Array | None = None,
    lidar_hyper: LidarHyper | None = None,
) -> Array:
    """One robot's DQN frame, uint8 [H + 1, W] (vmap over envs).

    Args:
        obs: the bound observer.
        model: MJX model; data: MJX data after kinematics.
        key: PRNG key for lidar noise (``None``: noise-free).
        lidar_hyper: lidar noise level.
    """
    return observe_parts(obs, model, data, key, lidar_hyper)[0]


def observe_parts(
    obs: DqnObserver,
    model: mjx.Model,
    data: mjx.Data,
    key: Array | None = None,
    lidar_hyper: LidarHyper | None = None,
) -> tuple[Array, Array, Array]:
    """``(frame uint8 [H + 1, W], target mask [H, W], lidar ranges [W] m)`` of one robot.

    The frame equals :func:`encode_frame` of :func:`~homing_jax.sensors.camera.render`'s grey
    image, target mask and the scan (see :func:`~homing_jax.sensors.camera.render_grey_u8`
    for the one exception: surfaces within a relative 6e-5 in depth). A reward that needs
    "target in sight" or the ranges gets them from the same render.
    """
    grey, target = render_grey_u8(obs.camera, model, data, obs.static.mark_target)
    ranges = scan(obs.lidar, model, data, key, lidar_hyper)
    return jnp.concatenate([grey, _lidar_row(ranges, obs.static)], axis=0), target, ranges


def stack_reset(frame: Array, n: int = 4) -> Array:
    """A stack [H, W, n] filled with ``frame`` [H, W] (start of an episode)."""
    return jnp.repeat(frame[..., None], n, axis=-1)


def stack_push(stack: Array, frame: Array) -> Array:
    """Drop the oldest frame of ``stack`` [H, W, n] and append ``frame`` [H, W] as the newest."""
    return jnp.concatenate([stack[..., 1:], frame[..., None].astype(stack.dtype)], axis=-1)
