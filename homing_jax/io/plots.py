"""Matplotlib figures written as PNG (Agg backend, no display needed)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from homing_jax.io.checkpoint import savefig_atomic


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def scene_patches(ax, mj_model, info) -> None:
    """Draw the scene's obstacles (boxes as rectangles, round geoms as circles) top-down."""
    import mujoco
    from matplotlib.patches import Circle, Polygon

    d = mujoco.MjData(mj_model)
    mujoco.mj_forward(mj_model, d)
    for g in (*info.obstacle_geoms, *info.target_geoms):
        t, size = int(mj_model.geom_type[g]), mj_model.geom_size[g]
        rgba = (
            mj_model.mat_rgba[mj_model.geom_matid[g]]
            if mj_model.geom_matid[g] >= 0
            else (mj_model.geom_rgba[g])
        )
        xy, mat = d.geom_xpos[g][:2], d.geom_xmat[g].reshape(3, 3)
        if t == mujoco.mjtGeom.mjGEOM_BOX:
            corners = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * size[:2]
            pts = corners @ mat[:2, :2].T + xy
            ax.add_patch(Polygon(pts, closed=True, color=rgba[:3], alpha=0.9))
        else:
            ax.add_patch(Circle(xy, size[0], color=rgba[:3], alpha=0.9))


def plot_trajectories(
    path: str | Path,
    scene,
    poses: np.ndarray,
    done: np.ndarray,
    title: str = "",
    first: np.ndarray | None = None,
) -> Path:
    """Top-down map of the scene with robot paths.

    Args:
        path: output PNG.
        scene: a loaded :class:`~homing_jax.sim.scene.Scene`.
        poses: ``[T + 1, n, 3]`` poses (``poses[j + 1]`` after step ``j``).
        done: ``[T, n]`` episode ends; without ``first`` the paths break after them (a
            ``same_step`` autoreset: the ending step already returns the new episode's pose).
        title: figure title.
        first: ``[T, n]`` ``Timestep.first`` of the steps; when given, paths break where a new
            episode starts (a ``next_step`` autoreset keeps the last pose of an episode and
            starts the next one on the following call).
    """
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5.5, 5.5))
    scene_patches(ax, scene.mj_model, scene.info)
    n = poses.shape[1]
    colors = plt.cm.viridis(np.linspace(0, 1, max(n, 2)))
    for i in range(min(n, 16)):
        seg_start = 0
        breaks = first if first is not None else done
        ends = list(np.nonzero(breaks[:, i])[0] + 1) + [poses.shape[0]]
        for e in ends:
            ax.plot(poses[seg_start:e, i, 0], poses[seg_start:e, i, 1], color=colors[i], lw=1)
            seg_start = e
        ax.plot(poses[0, i, 0], poses[0, i, 1], "o", color=colors[i], ms=3)
    sp = scene.info.spawn_xy
    ax.plot(sp[:, 0], sp[:, 1], "x", color="orange", ms=5, label="spawn sites")
    x0, x1, y0, y1 = scene.info.extent_xy
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    ax.set_title(title, fontsize=9)
    ax.legend(loc="upper right", fontsize=7)
    path = savefig_atomic(fig, path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path
