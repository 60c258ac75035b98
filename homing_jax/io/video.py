"""Animated GIFs of recorded episodes: the map with the path, what the robot sees, its Q-values.

Each frame has three or four panels: the top-down scene (obstacles, targets, the path so far
and the robot's heading), the robot's view (its camera frame, or the observation drawn as
stripes / an image when there is no camera), what the learner reads when that is not the camera
image itself (the facing task's retina: one cell per stripe, coloured by its value, the stripes
outlined on the camera frame) and the Q-values per action, named, with the chosen one marked
and the actions the learner may not take yet (a developmental mask) greyed out. The
episodes come from :func:`homing_jax.engine.episode.record_episodes` (anything with the same
fields: ``pose``, ``obs``, ``view``, ``q``, ``action``, ``reward``, ``terminated``, ``ret``).
GIFs are written with Pillow (the ``[video]`` extra; matplotlib already depends on it).
"""

from __future__ import annotations

import dataclasses
import io
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from homing_jax.io.checkpoint import atomic_write_bytes
from homing_jax.io.plots import _plt, geom_rgba, scene_patches


@dataclasses.dataclass
class EpisodeScene:
    """What the map panel needs: the MuJoCo model and scene info, and labels.

    Attributes:
        mj_model: the scene's ``mujoco.MjModel``.
        info: its ``SceneInfo`` (``extent_xy``, obstacle and target geoms).
        action_names: a label per action (default ``a0, a1, ...``).
        title: shown above the panels (which run: config and seed).
        obs_labels: a label per observation dim when the observation is a vector read off the
            camera image (a retina's stripes): it is drawn as its own panel, one cell per dim.
        obs_order: the order the cells are drawn in, left to right (default: dims in order).
        obs_rgb: the colour of a dim at value 1 (0 is white; a retina: its hue).
        obs_columns: ``(first, last)`` camera-image column of each dim, outlined on the view.
        obs_title: the title of that panel.
        obs_read: a bool per dim, whether the learner reads it yet (perceptual growth masks
            the outer stripes until it opens them); an unread dim's cell is greyed out.
    """

    mj_model: Any
    info: Any
    action_names: Sequence[str] | None = None
    title: str = ""
    obs_labels: Sequence[str] | None = None
    obs_order: Sequence[int] | None = None
    obs_rgb: tuple[float, float, float] = (0.1, 0.3, 0.9)
    obs_columns: Sequence[tuple[int, int]] | None = None
    obs_title: str = "what the learner reads"
    obs_read: Sequence[bool] | None = None


MASKED_RGBA = (0.82, 0.82, 0.82, 1.0)  # a Q bar of an action the learner may not take yet
CHOSEN, OTHER = "tab:orange", "tab:blue"


def obs_cell_colours(values: np.ndarray, rgb: Sequence[float]) -> np.ndarray:
    """``[n, 3]`` colours of vector observation cells: white at 0, ``rgb`` at 1 (clipped)."""
    v = np.clip(np.asarray(values, np.float64), 0.0, 1.0)[:, None]
    return (1.0 - v) * 1.0 + v * np.asarray(rgb, np.float64)[None, :]


def _view_image(ep: Any, t: int) -> np.ndarray:
    """``[H, W, 3]`` in [0, 1] of frame ``t``: the camera, else the observation as a picture."""
    if ep.view is not None:
        return np.clip(np.asarray(ep.view[t], np.float32), 0.0, 1.0)
    obs = np.asarray(ep.obs[t], np.float32)
    if obs.ndim == 1:  # a vector (retina stripes, state, lidar): one grey stripe per entry
        lo, hi = float(np.min(ep.obs)), float(np.max(ep.obs))
        g = (obs - lo) / max(hi - lo, 1e-9)
        return np.repeat(np.repeat(g[None, :, None], 8, 0), 3, 2)
    if obs.ndim == 3 and obs.shape[-1] not in (1, 3):
        obs = obs[..., -1:]  # a frame stack: the newest frame
    img = obs / 255.0 if obs.max() > 1.0 else obs
    return np.repeat(img, 3, -1) if img.shape[-1] == 1 else img


class _Figure:
    """One matplotlib figure whose artists are updated per frame (not redrawn from scratch)."""

    def __init__(
        self,
        scene: EpisodeScene,
        num_actions: int,
        allowed: np.ndarray | None = None,
        sampled_targets: bool = False,
    ):
        plt = _plt()
        self.plt = plt
        self.scene = scene
        self.reads = scene.obs_labels is not None
        ratios = [1.0, 1.0, 0.7, 0.9] if self.reads else [1.1, 1.0, 0.9]
        self.fig, axes = plt.subplots(
            1, len(ratios), figsize=(3.1 * len(ratios), 3.9), gridspec_kw={"width_ratios": ratios}
        )
        self.ax_map, self.ax_view, self.ax_q = axes[0], axes[1], axes[-1]
        # each episode's own target (homing samples it per episode), else the model's
        scene_patches(self.ax_map, scene.mj_model, scene.info, targets=not sampled_targets)
        self.target = None
        if sampled_targets and scene.info.target_geoms:
            from matplotlib.patches import Circle

            g = scene.info.target_geoms[0]
            rgba = geom_rgba(scene.mj_model, g)
            r = float(scene.mj_model.geom_size[g][0])
            self.target = Circle((0.0, 0.0), r, color=rgba[:3], alpha=0.9, gid="target")
            self.ax_map.add_patch(self.target)
        x0, x1, y0, y1 = scene.info.extent_xy
        self.ax_map.set(xlim=(x0, x1), ylim=(y0, y1), aspect="equal", xticks=[], yticks=[])
        (self.path,) = self.ax_map.plot([], [], "-", color="tab:red", lw=1.2)
        (self.start,) = self.ax_map.plot([], [], "o", color="tab:red", ms=4)
        self.arrow = None
        self.ax_view.set(xticks=[], yticks=[])
        self.ax_view.set_title("what the robot sees", fontsize=9)
        self.image = None
        if self.reads:
            self._init_reads(axes[2])
        self.allowed = np.ones(num_actions, bool) if allowed is None else np.asarray(allowed, bool)
        names = list(scene.action_names or [f"a{i}" for i in range(num_actions)])
        self.bars = self.ax_q.bar(range(num_actions), np.zeros(num_actions), color=OTHER)
        self.ax_q.set_xticks(range(num_actions), names, fontsize=7, rotation=35, ha="right")
        for i, tick in enumerate(self.ax_q.get_xticklabels()):
            if not self.allowed[i]:  # the whole column greyed: the bar of a masked action is 0
                tick.set_color("0.55")
                self.ax_q.axvspan(i - 0.45, i + 0.45, color="0.9", zorder=0, gid="masked")
        masked = "\ngrey: not allowed yet" if not self.allowed.all() else ""
        self.ax_q.set_title(f"Q-values (orange: chosen){masked}", fontsize=9)
        self.suptitle = self.fig.suptitle(scene.title, fontsize=9)
        self.title = scene.title
        self.fig.tight_layout(rect=(0.0, 0.0, 1.0, 0.88))  # room for the two-line caption

    def _init_reads(self, ax) -> None:
        scene = self.scene
        n = len(scene.obs_labels)
        self.order = list(scene.obs_order) if scene.obs_order is not None else list(range(n))
        self.ax_reads = ax
        self.cells = ax.imshow(np.ones((1, n, 3)), interpolation="nearest", aspect="auto")
        ax.set_xticks(range(n), [scene.obs_labels[d] for d in self.order], fontsize=7)
        ax.set_yticks([])
        unread = "" if scene.obs_read is None or all(scene.obs_read) else "\ngrey: unread yet"
        ax.set_title(scene.obs_title + unread, fontsize=9)
        self.cell_text = [ax.text(j, 0, "", ha="center", va="center", fontsize=8) for j in range(n)]
        read = np.ones(n, bool) if scene.obs_read is None else np.asarray(scene.obs_read, bool)
        self.read = read[self.order]  # per cell, left to right
        for j in np.nonzero(~self.read)[0]:
            ax.get_xticklabels()[j].set_color("0.55")
        for lo, hi in scene.obs_columns or ():  # where the stripes are read on the camera image
            self.ax_view.axvspan(lo - 0.5, hi + 0.5, fill=False, ec="yellow", lw=0.8)

    def _draw_reads(self, obs: np.ndarray) -> None:
        v = np.asarray(obs, np.float64)[self.order]
        rgb = obs_cell_colours(v, self.scene.obs_rgb)
        rgb[~self.read] = MASKED_RGBA[:3]  # a dim the learner does not read yet
        self.cells.set_data(rgb[None])
        for j, t in enumerate(self.cell_text):
            t.set_text(f"{v[j]:.2f}" if self.read[j] else f"{v[j]:.2f}\nunread")
            t.set_color("w" if v[j] > 0.55 and self.read[j] else "k")

    def draw(self, ep: Any, e: int, t: int, q_lim: tuple[float, float]) -> np.ndarray:
        pose = np.asarray(ep.pose)
        if self.target is not None and getattr(ep, "target", None) is not None:
            self.target.set_center((float(ep.target[0]), float(ep.target[1])))
        self.path.set_data(pose[: t + 1, 0], pose[: t + 1, 1])
        self.start.set_data(pose[:1, 0], pose[:1, 1])
        if self.arrow is not None:
            self.arrow.remove()
        x, y, yaw = (float(v) for v in pose[t])
        span = float(np.ptp(np.asarray(self.ax_map.get_xlim())))
        L = 0.06 * span
        self.arrow = self.ax_map.arrow(
            x, y, L * np.cos(yaw), L * np.sin(yaw), width=0.012 * span, color="k"
        )
        img = _view_image(ep, t)
        if ep.view is None and self.image is None:  # no camera: the panel is the observation
            vector = np.asarray(ep.obs).ndim == 2  # [F, dim]: drawn as grey stripes
            words = "what the learner reads" + (":\none grey stripe per entry" if vector else "")
            self.ax_view.set_title(words, fontsize=9)
        if self.image is None or self.image.get_array().shape != img.shape:
            if self.image is not None:
                self.image.remove()
            self.image = self.ax_view.imshow(img, interpolation="nearest", aspect="auto")
        else:
            self.image.set_data(img)
        if self.reads:
            self._draw_reads(ep.obs[t])
        q = np.asarray(ep.q[t], np.float64)
        chosen = int(ep.action[t])
        for i, b in enumerate(self.bars):
            b.set_height(q[i])
            if not self.allowed[i]:
                b.set_color(MASKED_RGBA)
                b.set_hatch("//")
            else:
                b.set_color(CHOSEN if i == chosen else OTHER)
        self.ax_q.set_ylim(*q_lim)
        moves = len(ep.action) - 1
        end = "" if t < moves else (" terminated" if ep.terminated else " truncated")
        ret = float(np.sum(ep.reward[: t + 1]))
        self.suptitle.set_text(
            f"{self.title}\nepisode {e + 1}, move {t}/{moves}, return {ret:.2f}{end}"
        )
        self.fig.canvas.draw()
        return np.asarray(self.fig.canvas.buffer_rgba())[..., :3].copy()

    def close(self) -> None:
        self.plt.close(self.fig)


def render_frames(
    scene: EpisodeScene, episodes: Sequence[Any], say: Callable[[str], None] | None = None
) -> list[np.ndarray]:
    """RGB uint8 frames ``[H, W, 3]`` of every episode, one after the other; ``say`` gets a
    progress line every 20 frames and at the last."""
    num_actions = int(np.asarray(episodes[0].q).shape[-1])
    qs = np.concatenate([np.asarray(ep.q, np.float64).ravel() for ep in episodes])
    lo, hi = float(np.min(qs)), float(np.max(qs))
    pad = 0.1 * max(hi - lo, 1e-6)
    q_lim = (min(lo - pad, 0.0), max(hi + pad, 0.0))
    sampled = all(getattr(ep, "target", None) is not None for ep in episodes)
    fig = _Figure(scene, num_actions, getattr(episodes[0], "allowed", None), sampled)
    todo = [(e, ep, t) for e, ep in enumerate(episodes) for t in range(len(ep.action))]
    frames = []
    try:
        for i, (e, ep, t) in enumerate(todo, 1):
            frames.append(fig.draw(ep, e, t, q_lim))
            if say is not None and (i % 20 == 0 or i == len(todo)):
                say(f"frame {i}/{len(todo)}")
        return frames
    finally:
        fig.close()


def write_gif(
    path: str | Path,
    scene: EpisodeScene,
    episodes: Sequence[Any],
    fps: float = 4.0,
    say: Callable[[str], None] | None = None,
) -> Path:
    """Write the episodes as one looping animated GIF (``moves + 1`` frames per episode);
    ``say`` gets the drawing's progress lines."""
    from PIL import Image

    frames = [Image.fromarray(f) for f in render_frames(scene, episodes, say)]
    # every frame differs (its caption counts the moves), so none is merged into the previous
    buf = io.BytesIO()
    frames[0].save(
        buf,
        format="GIF",
        save_all=True,
        append_images=frames[1:],
        duration=int(1000 / fps),
        loop=0,
        optimize=False,
        disposal=1,
    )
    return atomic_write_bytes(path, buf.getvalue())
