"""Procedural room layouts as traced model fields: one room per env, one compiled program.

A *layout* is a handful of ``mjx.Model`` fields -- ``geom_pos``, ``geom_size``, ``geom_rgba``
and ``site_pos`` -- sampled from a key by the pure function :func:`sample_layout`. The scene's
movable partitions (by default its geoms named ``partition_*``) are shifted, stretched or
removed, every obstacle's colour is jittered, and the ``spawn_*`` sites (where the homing task
puts the robot and the target) are redrawn on a fixed candidate grid, away from the moved
boxes. ``jax.vmap`` over keys gives a batch of layouts; :func:`apply_layout` writes them into
the model, and :func:`model_axes` is the matching ``in_axes`` tree (0 on those four fields,
``None`` elsewhere), so ``jax.vmap(env.step, (0, 0, 0, None, model_axes(model)))`` steps every
robot in its own room without a recompile per layout (docs/architecture.md:
physics parameters are arguments).

Why these fields suffice:

* physics: the MJX collision functions read geom poses from ``mjx.Data`` (computed from
  ``geom_pos`` by kinematics) and box vertices from the traced ``geom_size``; contact pairs are
  static, so a *removed* partition is moved far below the floor and away from the room, where
  its bumper pair simply never touches;
* sensors: the ray caster reads the same poses and sizes. Partitions stay upright boxes on the
  world body (they are shifted and stretched along their own axes, never rotated), so the
  2.5-D column fast path, whose geom selection and vertical axes are decided on the host,
  stays exact. A removed box is seen by no level lidar ray (outside its height slab) and by
  no camera ray (a downward ray meets the floor first);
* colours: the camera shades a geom with its material's ``mat_rgba`` when it has one, and
  materials are shared (every partition uses one). :func:`layout_model` therefore bakes the
  material colour of each jittered geom into its ``geom_rgba`` and clears its ``geom_matid``
  once, on the host -- the default layout renders exactly as before -- and layouts then vary
  ``geom_rgba`` per geom;
* spawns: the homing task reads its spawn points from ``model.site_pos`` of the ``spawn_*``
  sites (sites have no physics), so the layout's spawn points are model fields as well.

Limits: connectivity is not checked (two moved partitions may wall off a spawn point: the
episode then times out); only world-body box partitions can move.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from flax import struct
from mujoco import mjx

from homing_jax.sim.scene import Scene

Array = jax.Array
# Where removed partitions go: far below the floor and outside any room.
_REMOVED_POS = (50.0, 50.0, -50.0)


@dataclasses.dataclass(frozen=True)
class LayoutStatic:
    """Static ranges of the layout distribution (hashable; changing it recompiles).

    Attributes:
        partition_prefix: geoms whose name starts with this move (world-body boxes only).
        shift_m: each partition's centre moves by U(-shift_m, shift_m) in x and in y.
        length_scale: its long horizontal half-extent is scaled by U(lo, hi).
        p_remove: probability that a partition is removed.
        colour_jitter: per-channel U(-j, j) added to every obstacle's colour.
        jitter_prefixes: geoms whose colour is jittered (name prefixes); ``()`` jitters every
            obstacle geom.
        grid_m: spacing of the spawn candidate grid.
        clearance_m: free space required around a spawn point on top of the bumper radius.
        min_separation_m: spawn points are at least this far apart where possible (above the
            target radius, so no episode starts at its goal).
    """

    partition_prefix: str = "partition_"
    shift_m: float = 1.0
    length_scale: tuple[float, float] = (0.6, 1.3)
    p_remove: float = 0.25
    colour_jitter: float = 0.2
    jitter_prefixes: tuple[str, ...] = ("wall", "partition")
    grid_m: float = 0.5
    clearance_m: float = 0.15
    min_separation_m: float = 1.5


@struct.dataclass
class LayoutFields:
    """The model fields of one layout (a leading batch axis when sampled for many envs).

    Attributes:
        geom_pos: ``[ngeom, 3]``; geom_size: ``[ngeom, 3]``; geom_rgba: ``[ngeom, 4]``.
        site_pos: ``[nsite, 3]`` (the spawn sites moved).
        removed: ``[n_partitions]`` bool, which partitions were removed (not a model field).
    """

    geom_pos: Array
    geom_size: Array
    geom_rgba: Array
    site_pos: Array
    removed: Array


_FIELDS = ("geom_pos", "geom_size", "geom_rgba", "site_pos")


def _name(m: mujoco.MjModel, kind, i: int) -> str:
    return mujoco.mj_id2name(m, kind, i) or ""


def partition_geoms(scene: Scene, static: LayoutStatic) -> tuple[int, ...]:
    """Ids of the movable partitions (raises if one is not a world-body box)."""
    m = scene.mj_model
    out = []
    for g in scene.info.obstacle_geoms:
        if not _name(m, mujoco.mjtObj.mjOBJ_GEOM, g).startswith(static.partition_prefix):
            continue
        if m.geom_bodyid[g] != 0 or m.geom_type[g] != mujoco.mjtGeom.mjGEOM_BOX:
            raise ValueError(f"partition geom {g} must be a box on the world body")
        out.append(int(g))
    return tuple(out)


def jitter_geoms(scene: Scene, static: LayoutStatic) -> tuple[int, ...]:
    """Ids of the obstacle geoms whose colour layouts jitter."""
    m, pre = scene.mj_model, static.jitter_prefixes
    names = {g: _name(m, mujoco.mjtObj.mjOBJ_GEOM, g) for g in scene.info.obstacle_geoms}
    return tuple(int(g) for g, n in names.items() if not pre or n.startswith(pre))


def spawn_sites(scene: Scene) -> np.ndarray:
    """Site ids of the scene's ``spawn_*`` sites, in ``SceneInfo.spawn_names`` order."""
    m = scene.mj_model
    return np.asarray(
        [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, n) for n in scene.info.spawn_names],
        np.int32,
    )


def layout_model(scene: Scene, static: LayoutStatic) -> mjx.Model:
    """The scene's model with the jittered geoms' material colour moved into ``geom_rgba``.

    Renders exactly like ``scene.mjx_model`` (same colours), but each jittered geom then takes
    its colour from its own ``geom_rgba``, which layouts vary per geom.
    """
    m = scene.mj_model
    ids = np.asarray(jitter_geoms(scene, static), np.int32)
    rgba = np.array(m.geom_rgba, np.float32)
    matid = np.array(m.geom_matid, np.int32)
    for g in ids:
        if matid[g] >= 0:
            rgba[g] = m.mat_rgba[matid[g]]
            matid[g] = -1
    mx = scene.mjx_model
    return mx.replace(geom_rgba=jnp.asarray(rgba), geom_matid=jnp.asarray(matid))


def _candidates(scene: Scene, static: LayoutStatic) -> np.ndarray:
    """The fixed spawn candidate grid over the obstacles' bounding box, ``[C, 2]``."""
    x0, x1, y0, y1 = scene.info.extent_xy
    xs = np.arange(x0 + static.grid_m / 2, x1, static.grid_m)
    ys = np.arange(y0 + static.grid_m / 2, y1, static.grid_m)
    gx, gy = np.meshgrid(xs, ys)
    return np.stack([gx.ravel(), gy.ravel()], -1).astype(np.float32)


def _free(scene: Scene, cand: Array, pos: Array, size: Array, margin: float) -> Array:
    """``[C]`` bool: candidate farther than ``margin`` from every obstacle footprint."""
    m = scene.mj_model
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    free = jnp.ones(cand.shape[0], bool)
    for g in scene.info.obstacle_geoms:
        # world xy: the host pose, shifted by how far the layout moved the geom (world body)
        xy = jnp.asarray(d.geom_xpos[g, :2]) + (pos[g, :2] - m.geom_pos[g, :2])
        dx, dy = cand[:, 0] - xy[0], cand[:, 1] - xy[1]
        if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX:
            rot = d.geom_xmat[g].reshape(3, 3)  # layouts never rotate a geom
            lx = rot[0, 0] * dx + rot[1, 0] * dy
            ly = rot[0, 1] * dx + rot[1, 1] * dy
            qx = jnp.maximum(jnp.abs(lx) - size[g, 0], 0.0)
            qy = jnp.maximum(jnp.abs(ly) - size[g, 1], 0.0)
            gap = jnp.hypot(qx, qy)
        else:  # round footprints; the bounding radius is conservative for the rest
            r = m.geom_size[g, 0] if m.geom_type[g] != mujoco.mjtGeom.mjGEOM_PLANE else 0.0
            gap = jnp.hypot(dx, dy) - float(max(r, 0.0))
        free &= gap > margin
    return free


def _pick_spawns(key: Array, cand: Array, free: Array, n: int, min_sep: float) -> Array:
    """``n`` random free candidates at least ``min_sep`` apart where possible, ``[n, 2]``."""
    u = jax.random.uniform(key, (cand.shape[0],))
    taken = jnp.zeros(cand.shape[0], bool)
    near = jnp.zeros(cand.shape[0], bool)
    out = []
    for _ in range(n):  # static unroll: n is the scene's spawn-site count
        # prefer free, far candidates; fall back to merely free ones when none is far enough
        score = jnp.where(free & ~taken, u, -2.0) + jnp.where(near, 0.0, 2.0)
        k = jnp.argmax(score)
        out.append(cand[k])
        taken = taken.at[k].set(True)
        near |= jnp.linalg.norm(cand - cand[k], axis=-1) < min_sep
    return jnp.stack(out)


def sample_layout(key: Array, scene: Scene, static: LayoutStatic) -> tuple[LayoutFields, Array]:
    """Sample one layout (pure; ``jax.vmap`` over keys for one per env).

    Args:
        key: PRNG key.
        scene: the scene whose partitions and spawn sites are randomised.
        static: the layout distribution.

    Returns:
        ``(fields, spawn_xy)``: the :class:`LayoutFields` (``site_pos`` already holds the new
        spawn points) and the spawn points ``[n_sites, 2]``, each outside every obstacle by at
        least the bumper radius plus ``static.clearance_m``.
    """
    m = scene.mj_model
    parts = np.asarray(partition_geoms(scene, static), np.int32)
    k_shift, k_len, k_rm, k_col, k_sp = jax.random.split(key, 5)
    pos = jnp.asarray(m.geom_pos, jnp.float32)
    size = jnp.asarray(m.geom_size, jnp.float32)
    removed = jnp.zeros((len(parts),), bool)
    if len(parts):
        x0, x1, y0, y1 = scene.info.extent_xy
        shift = jax.random.uniform(
            k_shift, (len(parts), 2), minval=-static.shift_m, maxval=static.shift_m
        )
        xy = pos[parts, :2] + shift
        xy = jnp.stack([jnp.clip(xy[:, 0], x0, x1), jnp.clip(xy[:, 1], y0, y1)], -1)
        lo, hi = static.length_scale
        scale = jax.random.uniform(k_len, (len(parts),), minval=lo, maxval=hi)
        long_axis = np.argmax(m.geom_size[parts, :2], axis=1)  # static: the wall's length
        size = size.at[parts, long_axis].multiply(scale)
        removed = jax.random.bernoulli(k_rm, static.p_remove, (len(parts),))
        new = jnp.concatenate([xy, pos[parts, 2:]], -1)
        new = jnp.where(removed[:, None], jnp.asarray(_REMOVED_POS, jnp.float32), new)
        pos = pos.at[parts].set(new)
    base = layout_model(scene, static).geom_rgba
    jit_ids = np.asarray(jitter_geoms(scene, static), np.int32)
    noise = jax.random.uniform(
        k_col, (len(jit_ids), 3), minval=-static.colour_jitter, maxval=static.colour_jitter
    )
    rgba = base.at[jit_ids, :3].set(jnp.clip(base[jit_ids, :3] + noise, 0.0, 1.0))
    cand = jnp.asarray(_candidates(scene, static))
    margin = float(m.geom_size[scene.info.bumper_geom, 0]) + static.clearance_m
    free = _free(scene, cand, pos, size, margin)
    sites = spawn_sites(scene)
    spawn_xy = _pick_spawns(k_sp, cand, free, len(sites), static.min_separation_m)
    site_pos = jnp.asarray(m.site_pos, jnp.float32).at[sites, :2].set(spawn_xy)
    fields = LayoutFields(
        geom_pos=pos, geom_size=size, geom_rgba=rgba, site_pos=site_pos, removed=removed
    )
    return fields, spawn_xy


def sample_layouts(key: Array, scene: Scene, static: LayoutStatic, n: int) -> LayoutFields:
    """``n`` layouts with a leading batch axis (one per env)."""
    fields, _ = jax.vmap(lambda k: sample_layout(k, scene, static))(jax.random.split(key, n))
    return fields


def apply_layout(model: mjx.Model, fields: LayoutFields) -> mjx.Model:
    """``model`` with the layout's fields (batched fields give a batched model)."""
    return model.replace(**{f: getattr(fields, f) for f in _FIELDS})


def model_axes(model: mjx.Model) -> mjx.Model:
    """``in_axes`` of a model from :func:`apply_layout` on batched fields: 0 on them only."""
    axes = jax.tree.map(lambda _: None, model)
    return axes.replace(**{f: 0 for f in _FIELDS})


def resample_ended(
    key: Array, fields: Any, ended: Array, sample: Callable[[Array, int], Any], pool: int = 0
) -> Any:
    """``fields`` (one layout per robot, leading axis ``[n]``) with the robots where ``ended``
    given fresh layouts: the trainer's per-episode resampling (``TrainStatic.resample_layouts``).

    Args:
        key: PRNG key, consumed once (by ``sample``).
        fields: the current layouts, any pytree with leading axis ``[n]``.
        ended: ``[n]`` bool, robots whose episode ended on this move.
        sample: ``sample(key, m)`` -> ``m`` fresh layouts (leading axis ``[m]``).
        pool: 0 draws ``n`` layouts and keeps those of the ended robots (``jnp.where``: every
            robot's layout is sampled on every move); ``k > 0`` draws only ``k`` and gives the
            ``j``-th ended robot (robot order) ``pool[j]``; ended robots beyond the ``k``-th keep
            their layout for one more episode.
    """
    n = ended.shape[0]
    if pool == 0:
        fresh = sample(key, n)
        return jax.tree.map(lambda a, b: jnp.where(_bcast(ended, a), a, b), fresh, fields)
    fresh = sample(key, pool)
    rank = jnp.cumsum(ended) - 1  # index into the pool of each ended robot
    take = ended & (rank < pool)
    idx = jnp.clip(rank, 0, pool - 1)
    return jax.tree.map(lambda a, b: jnp.where(_bcast(take, b), a[idx], b), fresh, fields)


def _bcast(mask: Array, like: Array) -> Array:
    return mask.reshape(mask.shape + (1,) * (like.ndim - 1))
