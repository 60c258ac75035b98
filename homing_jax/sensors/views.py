"""What a robot sees, as host arrays: one camera frame and one lidar scan at a chosen pose.

Host-side helper of pictures (``homing-jax render``): the robot is placed in the C model, the
JAX camera and lidar render once, and numpy arrays come back in a :class:`RobotView`. Drawing
them is :func:`homing_jax.io.images.write_view_png`'s, which knows no sensors, so the picture
shows exactly what the sensors give a robot.
"""

from __future__ import annotations

import os

import jax
import mujoco
import numpy as np
from mujoco import mjx

from homing_jax.sensors.camera import CameraStatic, make_camera, render
from homing_jax.sensors.lidar import LidarStatic, beam_angles, cast_lidar, make_lidar
from homing_jax.sim.scene import Scene, load_scene
from homing_jax.types import RobotView


def place_robot(scene: Scene, pose: tuple[float, float, float] | None) -> mujoco.MjData:
    """C data of ``scene`` with its robot at ``pose = (x_m, y_m, yaw_rad)``, after forward.

    ``None`` places it on the first spawn site, facing the target.
    """
    m, info = scene.mj_model, scene.info
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    if pose is None:
        x, y = (float(v) for v in info.spawn_xy[0])
        tx, ty = d.xpos[info.target_body][:2]
        yaw = float(np.arctan2(ty - y, tx - x))  # face the target
    else:
        x, y, yaw = (float(v) for v in pose)
    a = info.qpos_adr
    d.qpos[a : a + 7] = [x, y, 0.0, np.cos(0.5 * yaw), 0.0, 0.0, np.sin(0.5 * yaw)]
    mujoco.mj_forward(m, d)
    return d


def robot_view(
    scene: str | os.PathLike | Scene,
    width: int = 84,
    height: int = 84,
    pose: tuple[float, float, float] | None = None,
    hfov_deg: float = 62.2,
    n_beams: int = 84,
    max_range_m: float = 3.5,
) -> RobotView:
    """Render one robot's camera and lidar in a scene, on the host.

    Args:
        scene: a loaded scene, a scene name (``homing-jax list``) or an MJCF path.
        width / height / hfov_deg: the camera.
        pose: robot ``(x_m, y_m, yaw_rad)``; default: the first spawn site, facing the target.
        n_beams / max_range_m: the lidar.

    Returns:
        The :class:`RobotView`.
    """
    sc = scene if isinstance(scene, Scene) else load_scene(scene)
    d = place_robot(sc, pose)
    dx = mjx.put_data(sc.mj_model, d)
    cam = make_camera(sc, CameraStatic(width=width, height=height, hfov_deg=hfov_deg))
    lid_st = LidarStatic(n_beams=n_beams, max_range_m=max_range_m)
    lidar = make_lidar(sc, lid_st)
    img, (origin, hits) = jax.tree.map(
        np.asarray,
        jax.jit(lambda x: (render(cam, sc.mjx_model, x), cast_lidar(lidar, sc.mjx_model, x)))(dx),
    )
    in_range = (hits.geom >= 0) & (hits.dist <= max_range_m)
    return RobotView(
        scene=sc,
        data=d,
        rgb=img.rgb,
        depth=img.depth,
        seg=img.seg,
        target=img.target,
        lidar_origin=origin,
        ranges=np.where(in_range, hits.dist, max_range_m),
        in_range=in_range,
        beam_angles=beam_angles(lid_st),
        hfov_deg=hfov_deg,
    )
