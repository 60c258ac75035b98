"""Greedy test episodes of a homing policy: success, collision, mean steps and SPL.

The report tests a model for 100 episodes (Table 1: 100/100 in room8; 52/100 for the room8
model in room10_partitions; 63/100 after the Table 2 retrain). :func:`evaluate` runs
``n_episodes`` robots in parallel, each for exactly one episode with greedy actions (the env
autoresets, so a robot's outcome is taken at its *first* ``done``; an episode ends within
``max_steps`` calls in either autoreset mode), and returns:

* ``success_rate``, ``collision_rate``, ``timeout_rate``;
* ``mean_steps`` (moves per episode, all episodes) and ``mean_steps_success``;
* ``spl`` -- Success weighted by (normalised inverse) Path Length (Anderson et al. 2018):
  ``SPL = mean_i S_i * l_i / max(p_i, l_i)`` with ``S_i`` success, ``p_i`` the path the robot
  drove and ``l_i`` the shortest collision-free path from its start to within the target radius.
  ``l_i`` comes from Dijkstra on an 8-connected occupancy grid of the scene whose obstacles are
  inflated by the robot's bumper radius (:func:`occupancy_grid`, :func:`geodesic_distance`).

The policy is an :class:`~homing_jax.types.EvalPolicy` (the trainer builds it from any learner
and its frame stacking), so this module knows no learner. Cross-scene tests evaluate the same
policy in another scene's task; the observation shapes of every homing mode are scene
independent.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from homing_jax.sim import robot
from homing_jax.sim.carry import batched_like
from homing_jax.sim.scene import Scene
from homing_jax.types import EvalPolicy

Array = jax.Array


# -- occupancy grid and shortest paths ---------------------------------------------------------


def occupancy_grid(
    scene: Scene, resolution_m: float = 0.05, inflate_m: float | None = None
) -> tuple[np.ndarray, tuple[float, float]]:
    """Rasterise the scene's obstacles (boxes, cylinders, spheres, capsules) into a grid.

    Args:
        scene: the loaded scene.
        resolution_m: cell size.
        inflate_m: obstacle inflation (default: the bumper's radius, the robot's clearance).

    Returns:
        ``(blocked [ny, nx] bool, (x0, y0))``, the world position of cell ``[0, 0]``'s centre.
    """
    m = scene.mj_model
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    if inflate_m is None:
        inflate_m = float(m.geom_size[scene.info.bumper_geom][0])
    xmin, xmax, ymin, ymax = scene.info.extent_xy
    xs = np.arange(xmin, xmax + 1e-9, resolution_m)
    ys = np.arange(ymin, ymax + 1e-9, resolution_m)
    px, py = np.meshgrid(xs, ys)  # [ny, nx]
    blocked = np.zeros(px.shape, bool)
    for g in scene.info.obstacle_geoms:
        blocked |= _geom_covers(m, d, g, px, py, inflate_m)
    return blocked, (float(xs[0]), float(ys[0]))


def _geom_covers(m, d, g: int, px: np.ndarray, py: np.ndarray, r: float) -> np.ndarray:
    """Cells whose centre is within ``r`` of geom ``g``'s horizontal footprint."""
    t, size = m.geom_type[g], m.geom_size[g]
    pos, mat = d.geom_xpos[g], d.geom_xmat[g].reshape(3, 3)
    dx, dy = px - pos[0], py - pos[1]
    # local coordinates of the cell centres (rotation about any axis projected to the plane)
    lx = mat[0, 0] * dx + mat[1, 0] * dy
    ly = mat[0, 1] * dx + mat[1, 1] * dy
    if t == mujoco.mjtGeom.mjGEOM_BOX:
        qx, qy = np.maximum(np.abs(lx) - size[0], 0.0), np.maximum(np.abs(ly) - size[1], 0.0)
        return np.hypot(qx, qy) <= r
    if t in (mujoco.mjtGeom.mjGEOM_CYLINDER, mujoco.mjtGeom.mjGEOM_SPHERE):
        return np.hypot(dx, dy) <= size[0] + r
    if t == mujoco.mjtGeom.mjGEOM_CAPSULE:
        axis = mat[:2, 2] * size[1]  # half segment, projected to the plane
        seg2 = float(axis @ axis)
        s = np.clip((dx * axis[0] + dy * axis[1]) / max(seg2, 1e-12), -1.0, 1.0)
        return np.hypot(dx - s * axis[0], dy - s * axis[1]) <= size[0] + r
    return np.zeros(px.shape, bool)  # planes (the floor) and others do not block


def geodesic_distance(blocked: np.ndarray, goal: tuple[int, int], resolution_m: float):
    """Shortest 8-connected path lengths (m) from every cell to ``goal`` (row, col).

    Blocked cells are impassable (the goal cell itself is always passable); diagonal moves
    must not cut a blocked corner. Unreachable cells are ``inf``.
    """
    ny, nx = blocked.shape
    free = ~blocked
    free[goal] = True
    idx = np.arange(ny * nx).reshape(ny, nx)
    fi, fj = np.nonzero(free)
    rows, cols, w = [], [], []
    for di, dj in ((0, 1), (1, 0), (1, 1), (1, -1)):
        i2, j2 = fi + di, fj + dj
        ok = (i2 < ny) & (j2 >= 0) & (j2 < nx)
        a_i, a_j, b_i, b_j = fi[ok], fj[ok], i2[ok], j2[ok]
        ok = free[b_i, b_j]
        if di and dj:  # a diagonal move needs both side cells free (no corner cutting)
            ok &= free[b_i, a_j] & free[a_i, b_j]
        rows.append(idx[a_i[ok], a_j[ok]])
        cols.append(idx[b_i[ok], b_j[ok]])
        w.append(np.full(int(ok.sum()), resolution_m * (np.sqrt(2.0) if di and dj else 1.0)))
    r, c, ww = np.concatenate(rows), np.concatenate(cols), np.concatenate(w)
    graph = coo_matrix((ww, (r, c)), shape=(ny * nx, ny * nx)).tocsr()
    dist = dijkstra(graph, directed=False, indices=int(idx[goal]))
    return dist.reshape(ny, nx)


def spl(success: np.ndarray, shortest_m: np.ndarray, path_m: np.ndarray) -> float:
    """``mean_i S_i * l_i / max(p_i, l_i)`` (0 terms for failures; 1 for a zero-length task)."""
    s = np.asarray(success, bool)
    lv, pv = np.asarray(shortest_m, float), np.asarray(path_m, float)
    ratio = np.where(np.maximum(pv, lv) > 0, lv / np.maximum(np.maximum(pv, lv), 1e-12), 1.0)
    return float(np.mean(np.where(s, ratio, 0.0)))


class ShortestPaths:
    """Geodesic distance fields of a scene, one per target spawn site (host side, cached)."""

    def __init__(self, scene: Scene, resolution_m: float = 0.05):
        self.res = resolution_m
        self.blocked, self.origin = occupancy_grid(scene, resolution_m)
        self.sites = np.asarray(scene.info.spawn_xy, float)
        self.fields = [
            geodesic_distance(self.blocked, self.cell(xy), self.res) for xy in self.sites
        ]

    def cell(self, xy) -> tuple[int, int]:
        """Grid (row, col) of a world point, clipped to the grid."""
        ny, nx = self.blocked.shape
        j = int(np.clip(round((xy[0] - self.origin[0]) / self.res), 0, nx - 1))
        i = int(np.clip(round((xy[1] - self.origin[1]) / self.res), 0, ny - 1))
        return i, j

    def length(self, start_xy, target_xy, radius_m: float) -> float:
        """Shortest path from ``start_xy`` to within ``radius_m`` of ``target_xy``."""
        site = int(np.argmin(np.linalg.norm(self.sites - np.asarray(target_xy), axis=1)))
        d = self.fields[site][self.cell(start_xy)]
        if not np.isfinite(d):  # start cell inside the inflation: fall back to a straight line
            d = float(np.linalg.norm(np.asarray(start_xy) - np.asarray(target_xy)))
        return max(float(d) - radius_m, 0.0)

    def lengths_jax(self, start_xy: Array, target_xy: Array, radius_m: Array) -> Array:
        """Jittable :meth:`length` for ``[n, 2]`` starts and targets -> ``[n]``."""
        fields = jnp.asarray(np.stack(self.fields), jnp.float32)  # [sites, ny, nx]
        sites = jnp.asarray(self.sites, jnp.float32)
        ny, nx = self.blocked.shape
        site = jnp.argmin(jnp.linalg.norm(sites[None] - target_xy[:, None], axis=-1), axis=1)
        j = jnp.clip(jnp.round((start_xy[:, 0] - self.origin[0]) / self.res), 0, nx - 1)
        i = jnp.clip(jnp.round((start_xy[:, 1] - self.origin[1]) / self.res), 0, ny - 1)
        d = fields[site, i.astype(jnp.int32), j.astype(jnp.int32)]
        d = jnp.where(jnp.isfinite(d), d, jnp.linalg.norm(start_xy - target_xy, axis=-1))
        return jnp.maximum(d - radius_m, 0.0)


# -- greedy episodes ---------------------------------------------------------------------------


def greedy_episodes(env: Any, n_episodes: int):
    """Build ``run(key, policy, task_hyper, model) -> dict of [n_episodes] arrays``.

    Each robot plays one greedy episode (``max_steps`` moves are scanned; moves after its first
    ``done`` are ignored). Outputs: ``success``, ``collision``, ``steps``, ``path_m``,
    ``start_xy`` [n, 2], ``target_xy`` [n, 2].
    """

    move_s = float(env.static.drive.substeps * env.scene.mj_model.opt.timestep)

    def run(key, policy: EvalPolicy, hyper, model):
        k0, k_run = jax.random.split(key)
        state, ts = jax.vmap(env.reset, (0, None, None))(
            jax.random.split(k0, n_episodes), hyper, model
        )
        pose0 = jax.vmap(robot.pose, (0, None))(state.data, env.info)
        init = {
            "state": state,
            "obs": ts.obs,
            "first": ts.first,
            "pstate": policy.init(ts.obs),
            "alive": jnp.ones((n_episodes,), bool),
            "success": jnp.zeros((n_episodes,), bool),
            "collision": jnp.zeros((n_episodes,), bool),
            "steps": jnp.zeros((n_episodes,), jnp.int32),
            "path_m": jnp.zeros((n_episodes,), jnp.float32),
        }

        def body(c, k):
            action, pstate = policy.act(c["pstate"], c["obs"], c["first"])
            st, ts = jax.vmap(env.step, (0, 0, 0, None, None))(
                jax.random.split(k, n_episodes), c["state"], action, hyper, model
            )
            v, _ = jax.vmap(env.command, (0, None))(action, hyper)
            a = c["alive"]
            done = ts.terminated | ts.truncated
            out = {
                "state": st,
                "obs": ts.obs,
                "first": ts.first,
                "pstate": pstate,
                "alive": a & ~done,
                "success": c["success"] | (a & done & (ts.metrics["success"] > 0)),
                "collision": c["collision"] | (a & ts.terminated & (ts.metrics["collision"] > 0)),
                "steps": c["steps"] + a.astype(jnp.int32),
                # the commanded arc length of the move (a same_step autoreset would hide the
                # reached pose)
                "path_m": c["path_m"] + jnp.where(a, jnp.abs(v) * move_s, 0.0),
            }
            return out, None

        keys = jax.random.split(k_run, env.static.max_steps)
        # the episode flags and counters batched from the start when runs are vmapped
        # (sim/carry.py): no extra batching pass of the body for them
        flags = ("first", "alive", "success", "collision", "steps", "path_m")
        init.update(batched_like({k: init[k] for k in flags}, k_run))
        final, _ = jax.lax.scan(body, init, keys)
        return {
            "success": final["success"],
            "collision": final["collision"],
            "steps": final["steps"],
            "path_m": final["path_m"],
            "start_xy": pose0[:, :2],
            "target_xy": state.task.target_xy,
        }

    return run


def summarize(out: dict[str, Array], shortest_m: Array) -> dict[str, Array]:
    """Metrics of :func:`greedy_episodes` outputs given each episode's shortest path (jittable).

    Returns scalars: episodes, success_rate, collision_rate, timeout_rate, mean_steps,
    mean_steps_success (0 when no success), mean_shortest_m, spl.
    """
    succ = jnp.asarray(out["success"], bool)
    coll = jnp.asarray(out["collision"], bool)
    steps = jnp.asarray(out["steps"], jnp.float32)
    lv = jnp.asarray(shortest_m, jnp.float32)
    pv = jnp.asarray(out["path_m"], jnp.float32)
    longest = jnp.maximum(pv, lv)
    ratio = jnp.where(longest > 0, lv / jnp.maximum(longest, 1e-12), 1.0)
    n_succ = jnp.sum(succ)
    return {
        "episodes": jnp.float32(succ.size),
        "success_rate": jnp.mean(succ),
        "collision_rate": jnp.mean(coll),
        "timeout_rate": jnp.mean(~succ & ~coll),
        "mean_steps": jnp.mean(steps),
        "mean_steps_success": jnp.sum(steps * succ) / jnp.maximum(n_succ, 1),
        "mean_shortest_m": jnp.mean(lv),
        "spl": jnp.mean(jnp.where(succ, ratio, 0.0)),
    }


def make_evaluator(env: Any, n_episodes: int = 100, grid_res_m: float = 0.05):
    """Build a jittable ``evaluator(key, policy, task_hyper, model=None) -> metrics``.

    The occupancy grid and distance fields are computed once here, on the host; the returned
    function is pure, so ``launch.sweep`` can vmap it over runs.
    """
    paths = ShortestPaths(env.scene, grid_res_m)
    run = greedy_episodes(env, n_episodes)

    def evaluator(key, policy, hyper, model=None):
        model = env.scene.mjx_model if model is None else model
        out = run(key, policy, hyper, model)
        short = paths.lengths_jax(out["start_xy"], out["target_xy"], hyper.target_radius_m)
        return summarize(out, short)

    return evaluator


class HomingEvaluator:
    """Greedy test episodes in the task's scene (see ``tasks/homing_eval.py``)."""

    def __init__(self, fn):
        self._fn = fn

    def evaluate(self, key: Array, policy: Any, hyper: Any, model: Any) -> dict:
        """success_rate, collision_rate, timeout_rate, mean_steps, mean_steps_success,
        mean_shortest_m, spl, episodes of ``policy`` (jittable)."""
        return self._fn(key, policy, hyper, model)
