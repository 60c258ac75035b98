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


def geom_rgba(mj_model, g: int) -> np.ndarray:
    """The RGBA a geom is drawn in: its material's colour, else its own ``geom_rgba``."""
    m = mj_model.geom_matid[g]
    return mj_model.mat_rgba[m] if m >= 0 else mj_model.geom_rgba[g]


def scene_patches(ax, mj_model, info, targets: bool = True) -> None:
    """Draw the scene's obstacles (boxes as rectangles, round geoms as circles) top-down, and
    its target where the model puts it (``targets=False``: not; a caller that knows where the
    episodes' targets were sampled draws those instead, see :func:`trajectory_figure`)."""
    import mujoco
    from matplotlib.patches import Circle, Polygon

    d = mujoco.MjData(mj_model)
    mujoco.mj_forward(mj_model, d)
    for g in (*info.obstacle_geoms, *(info.target_geoms if targets else ())):
        t, size = int(mj_model.geom_type[g]), mj_model.geom_size[g]
        rgba = geom_rgba(mj_model, g)
        xy, mat = d.geom_xpos[g][:2], d.geom_xmat[g].reshape(3, 3)
        if t == mujoco.mjtGeom.mjGEOM_BOX:
            corners = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * size[:2]
            pts = corners @ mat[:2, :2].T + xy
            ax.add_patch(Polygon(pts, closed=True, color=rgba[:3], alpha=0.9))
        else:
            ax.add_patch(Circle(xy, size[0], color=rgba[:3], alpha=0.9))


def episode_segments(breaks: np.ndarray, n_poses: int) -> list[tuple[int, int]]:
    """``(start, end)`` pose index ranges of one robot's episodes: a new one starts at pose
    ``j + 1`` wherever ``breaks[j]`` (``Timestep.first``, or ``done`` of a ``same_step`` reset)."""
    ends = [int(e) for e in np.nonzero(breaks)[0] + 1 if e < n_poses] + [n_poses]
    starts = [0, *ends[:-1]]
    return [(a, b) for a, b in zip(starts, ends, strict=True) if b > a]


def trajectory_figure(
    scene,
    poses: np.ndarray,
    done: np.ndarray,
    title: str = "",
    first: np.ndarray | None = None,
    targets: np.ndarray | None = None,
    max_robots: int = 16,
):
    """The figure of :func:`plot_trajectories` (pyplot; the caller closes it).

    With ``targets`` (``[T + 1, n, 2]``, the target's x, y in the state of each pose, as
    :func:`~homing_jax.engine.rollout.make_rollout` returns them) every drawn episode's own
    sampled target is a disc of the target's size and colour ringed in its robot's colour
    (artists with ``gid="target"``, one per episode, centred on ``targets[start, robot]``);
    without, the target is drawn where the scene model puts it.
    """
    from matplotlib.lines import Line2D
    from matplotlib.patches import Circle

    plt = _plt()
    fig, ax = plt.subplots(figsize=(5.5, 5.5))
    scene_patches(ax, scene.mj_model, scene.info, targets=targets is None)
    n = poses.shape[1]
    colors = plt.cm.viridis(np.linspace(0, 1, max(n, 2)))
    tg = scene.info.target_geoms[0] if scene.info.target_geoms else None
    t_rgba = geom_rgba(scene.mj_model, tg)[:3] if tg is not None else (0.1, 0.7, 0.1)
    t_r = float(scene.mj_model.geom_size[tg][0]) if tg is not None else 0.2
    breaks = first if first is not None else done
    for i in range(min(n, max_robots)):
        for a, b in episode_segments(breaks[:, i], poses.shape[0]):
            ax.plot(poses[a:b, i, 0], poses[a:b, i, 1], color=colors[i], lw=1)
            if targets is not None:
                xy = (float(targets[a, i, 0]), float(targets[a, i, 1]))
                disc = Circle(xy, t_r, facecolor=t_rgba, edgecolor=colors[i], lw=1.5, alpha=0.8)
                disc.set_gid("target")
                ax.add_patch(disc)
        ax.plot(poses[0, i, 0], poses[0, i, 1], "o", color=colors[i], ms=3)
    sp = scene.info.spawn_xy
    ax.plot(sp[:, 0], sp[:, 1], "x", color="orange", ms=5, label="spawn sites")
    handles = ax.get_legend_handles_labels()[0]
    if targets is not None:
        label = "each episode's sampled target (ring: its robot's colour)"
        handles.append(Line2D([], [], ls="", marker="o", ms=8, mfc=t_rgba, mec="k", label=label))
    ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.05), fontsize=7, ncol=2)
    x0, x1, y0, y1 = scene.info.extent_xy
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    ax.set_title(title, fontsize=9)
    return fig


def plot_trajectories(
    path: str | Path,
    scene,
    poses: np.ndarray,
    done: np.ndarray,
    title: str = "",
    first: np.ndarray | None = None,
    targets: np.ndarray | None = None,
) -> Path:
    """Top-down map of the scene with robot paths (the first 16 robots) and their targets.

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
        targets: ``[T + 1, n, 2]`` the target position in the state of each pose: each
            episode's sampled target is drawn (see :func:`trajectory_figure`).
    """
    plt = _plt()
    fig = trajectory_figure(scene, poses, done, title, first, targets)
    path = savefig_atomic(fig, path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path
