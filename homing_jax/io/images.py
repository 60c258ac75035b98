"""Pictures of what a robot sees: one PNG with colour, depth, segmentation and a top-down map.

Host-side drawing only (numpy + matplotlib's object API, no pyplot state). The arrays come from
the sensors (:func:`homing_jax.sensors.views.robot_view` renders them); this module knows no
sensor: it draws the fields of :class:`RobotView`.
"""

from __future__ import annotations

import os
from pathlib import Path

import mujoco
import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Polygon
from scipy.spatial import ConvexHull, QhullError

from homing_jax.io.checkpoint import savefig_atomic
from homing_jax.types import RobotView

_T = mujoco.mjtGeom


def _hull(pts: np.ndarray) -> np.ndarray:
    """Convex hull of 2-D points, counter-clockwise; collinear points give their two ends."""
    pts = np.unique(np.round(pts, 9), axis=0)  # sorted: for collinear points, along the line
    if len(pts) < 3:
        return pts
    try:
        return pts[ConvexHull(pts).vertices]  # 2-D vertices come counter-clockwise
    except QhullError:  # no area (a segment seen from above)
        return pts[[0, -1]]


def _local_points(gtype: int, size: np.ndarray) -> np.ndarray:
    """Points whose hull is the geom's shape, in its local frame [N, 3]."""
    a = np.linspace(0.0, 2.0 * np.pi, 24, endpoint=False)
    ring = np.c_[np.cos(a), np.sin(a), np.zeros_like(a)]
    if gtype == _T.mjGEOM_BOX:
        return np.array(np.meshgrid(*[[-s, s] for s in size])).reshape(3, -1).T
    if gtype == _T.mjGEOM_SPHERE:
        return np.concatenate([ring, ring[:, [0, 2, 1]], ring[:, [2, 0, 1]]]) * size[0]
    if gtype == _T.mjGEOM_ELLIPSOID:
        return np.concatenate([ring, ring[:, [0, 2, 1]], ring[:, [2, 0, 1]]]) * size
    r, h = size[0], size[1]
    ends = [np.array([0.0, 0.0, -h]), np.array([0.0, 0.0, h])]
    if gtype == _T.mjGEOM_CYLINDER:
        return np.concatenate([ring * r + e for e in ends])
    sph = np.concatenate([ring, ring[:, [0, 2, 1]], ring[:, [2, 0, 1]]]) * r  # capsule
    return np.concatenate([sph + e for e in ends])


def footprint(m: mujoco.MjModel, d: mujoco.MjData, g: int) -> np.ndarray | None:
    """Top-down outline (xy polygon) of geom ``g``; ``None`` for planes."""
    if m.geom_type[g] == _T.mjGEOM_PLANE:
        return None
    pts = _local_points(int(m.geom_type[g]), m.geom_size[g])
    world = pts @ d.geom_xmat[g].reshape(3, 3).T + d.geom_xpos[g]
    return _hull(world[:, :2])


def _geom_rgb(m: mujoco.MjModel, g: int) -> np.ndarray:
    mat = m.geom_matid[g]
    return (m.mat_rgba[mat] if mat >= 0 else m.geom_rgba[g])[:3]


def _seg_image(m: mujoco.MjModel, seg: np.ndarray) -> np.ndarray:
    """Segmentation ids -> colours: each geom its own colour, a hash hue; sky black."""
    ids = np.maximum(seg, 0)
    rng = np.random.default_rng(0)
    pal = rng.uniform(0.15, 1.0, (m.ngeom, 3))
    out = pal[ids]
    out[seg < 0] = 0.0
    return out


def _draw_map(ax, view: RobotView) -> None:
    sc, d = view.scene, view.data
    m, info = sc.mj_model, sc.info
    for g in (*info.obstacle_geoms, *info.target_geoms):
        poly = footprint(m, d, g)
        if poly is not None:
            tgt = g in info.target_geoms
            ax.add_patch(
                Polygon(poly, closed=True, fc=_geom_rgb(m, g), ec="k" if tgt else "none", lw=1.5)
            )
    chassis = footprint(m, d, mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "chassis"))
    ax.add_patch(Polygon(chassis, closed=True, fc="0.2", ec="k"))
    yaw = np.arctan2(d.site_xmat[info.camera_site][3], d.site_xmat[info.camera_site][0])
    origin = view.lidar_origin
    for a, r, h in zip(view.beam_angles, view.ranges, view.in_range, strict=True):
        end = origin[:2] + r * np.array([np.cos(yaw + a), np.sin(yaw + a)])
        ax.plot(*np.c_[origin[:2], end], color="tab:red" if h else "0.6", lw=0.6, alpha=0.8)
    cam = d.site_xpos[info.camera_site][:2]
    for s in (-0.5, 0.5):  # the camera's field of view
        a = yaw + s * np.deg2rad(view.hfov_deg)
        ax.plot(*np.c_[cam, cam + 1.5 * np.array([np.cos(a), np.sin(a)])], "b--", lw=1)
    ax.set_aspect("equal")
    ax.autoscale_view()
    ax.set_title("map: lidar (red: hit, grey: out of range), camera fov (blue)")


def write_view_png(view: RobotView, out_path: str | os.PathLike, dpi: int = 110) -> Path:
    """Draw what a robot sees and write one PNG (folders are created).

    Args:
        view: the arrays (:class:`~homing_jax.types.RobotView`, from
            :func:`homing_jax.sensors.views.robot_view`).
        out_path: the PNG to write.
        dpi: resolution of the figure.

    Returns:
        The written path.
    """
    sc, d = view.scene, view.data
    h, w = view.depth.shape
    fig = Figure(figsize=(11, 9), dpi=dpi)
    axs = fig.subplots(2, 2)
    axs[0, 0].imshow(view.rgb, interpolation="nearest")
    axs[0, 0].set_title(f"colour {w}x{h}, hfov {view.hfov_deg:g} deg")
    im = axs[0, 1].imshow(view.depth, cmap="viridis_r", interpolation="nearest")
    fig.colorbar(im, ax=axs[0, 1], label="z-depth (m)")
    axs[0, 1].set_title("depth")
    axs[1, 0].imshow(_seg_image(sc.mj_model, view.seg), interpolation="nearest")
    if view.target.any():
        axs[1, 0].contour(view.target, levels=[0.5], colors="w", linewidths=1.5)
    axs[1, 0].set_title("segmentation (black: sky, white outline: target)")
    for ax in (axs[0, 0], axs[0, 1], axs[1, 0]):
        ax.set_xticks([])
        ax.set_yticks([])
    _draw_map(axs[1, 1], view)
    x, y = d.qpos[sc.info.qpos_adr : sc.info.qpos_adr + 2]
    fig.suptitle(f"{sc.info.name}: robot at ({x:.2f}, {y:.2f})")
    return savefig_atomic(fig, out_path)
