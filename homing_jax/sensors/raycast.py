"""Batched ray casting against MuJoCo primitives in JAX, with the semantics of ``mujoco.mj_ray``.

A ray is ``pnt + t * vec`` with ``t >= 0``; ``t`` is measured in units of ``|vec|`` (metres for a
unit ``vec``), as in ``mj_ray``. The rules, all checked against the C implementation in
``tests/test_raycast.py``:

* the hit is the smallest ``t >= 0`` at which the ray meets a geom surface, so an origin inside
  a geom reports where the ray *leaves* it (``mj_ray`` does the same);
* a plane is seen only from its front (+z) side; a plane size of 0 means infinite;
* equal distances go to the lowest geom id;
* no hit: ``dist = NO_HIT = -1.0``, ``geom = -1``, ``normal = 0`` -- never NaN or inf;
* ``normal`` is the outward unit normal at the hit point in the world frame (the exit face for
  an inside origin), like ``mj_ray``'s ``normal`` output.

Two casters share the primitive tests. :func:`cast_rays` (here) is exact for arbitrary rays:
every ray is tested against every selected geom as dense ``[rays, geoms]`` array math per geom
type, then min-reduced. :mod:`homing_jax.sensors.grid` holds the fast 2.5-D path of a *level*
sensor (upright prisms cast once per column and row, the floor once per row, the rest per
pixel with the tests here); both give the same hits up to float rounding (tested).

Which geoms a caster sees is decided once, on the host, by :func:`make_caster_spec` (static id
lists per type); their poses are read from the traced ``mjx.Data`` (``geom_xpos``, ``geom_xmat``)
and sizes from the traced ``mjx.Model`` at every call, so moved targets and per-env layouts are
seen. Meshes, height fields and SDFs are refused with :class:`UnsupportedGeomError`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from flax import struct
from mujoco import mjx

Array = jax.Array
NO_HIT = -1.0
_MINVAL = 1e-15  # mjMINVAL: below this a direction component counts as zero, as in mj_ray
_INF = jnp.inf
_REDUCERS = ("packed", "variadic", "unrolled")
_T = mujoco.mjtGeom
_KINDS = {
    int(_T.mjGEOM_PLANE): "plane",
    int(_T.mjGEOM_SPHERE): "sphere",
    int(_T.mjGEOM_CAPSULE): "capsule",
    int(_T.mjGEOM_ELLIPSOID): "ellipsoid",
    int(_T.mjGEOM_CYLINDER): "cylinder",
    int(_T.mjGEOM_BOX): "box",
}


class UnsupportedGeomError(ValueError):
    """A selected geom has a type the caster cannot intersect (mesh, height field, sdf)."""


@struct.dataclass
class Hits:
    """Ray hits; every field has the batch shape of the rays.

    Attributes:
        dist: ray parameter ``t`` of the hit (metres for unit directions), ``NO_HIT`` if none.
        geom: geom id hit, ``-1`` if none.
        normal: outward unit surface normal at the hit in world frame ``[..., 3]``, 0 if none.
    """

    dist: Array
    geom: Array
    normal: Array


@dataclasses.dataclass(frozen=True)
class CasterSpec:
    """Static geom selection of a caster (hashable; closed over by jitted code).

    Attributes:
        groups: ``(kind, geom ids)`` per geom type for the exact caster.
        column_ids: vertical prisms of the grid path, boxes first, then cylinders.
        column_axis: per column geom, which local axis is vertical (always 2 for cylinders).
        n_column_boxes: how many of ``column_ids`` are boxes.
        row_planes: infinite horizontal planes on static bodies (the floor): the grid path
            intersects them once per row.
        fallback: ``(kind, geom ids)`` the grid path casts per pixel.
        column_reduce: how the grid path picks the nearest prism per pixel: ``"packed"``
            (one integer min over distance|index keys, then the winner's bounds gathered),
            ``"variadic"`` (one min-reduction carrying distance, id and normal) or
            ``"unrolled"`` (a running min over a Python loop of geoms). Same hits; the choice
            is a speed knob of :func:`~homing_jax.sensors.grid.cast_grid` (lidars, depth/normal
            consumers). Shading cameras use :func:`~homing_jax.sensors.grid.cast_grid_lit`,
            whose carried chain measured fastest on the GPU (``benchmarks/RESULTS.md``).
    """

    groups: tuple[tuple[str, tuple[int, ...]], ...]
    column_ids: tuple[int, ...] = ()
    column_axis: tuple[int, ...] = ()
    n_column_boxes: int = 0
    row_planes: tuple[int, ...] = ()
    fallback: tuple[tuple[str, tuple[int, ...]], ...] = ()
    column_reduce: str = "variadic"

    @property
    def geoms(self) -> tuple[int, ...]:
        """Every geom the caster can hit, sorted."""
        return tuple(sorted(g for _, ids in self.groups for g in ids))


def _visible(m: mujoco.MjModel, g: int) -> bool:
    # mj_ray skips geoms whose (material's, when it has one) alpha is exactly 0
    mat = int(m.geom_matid[g])
    return (m.mat_rgba[mat, 3] if mat >= 0 else m.geom_rgba[g, 3]) != 0


def _vertical_axis(m: mujoco.MjModel, xmat: np.ndarray, g: int) -> int | None:
    """Local axis of ``g`` that points along world z, if ``g`` is an upright fixed prism."""
    body = int(m.geom_bodyid[g])
    if m.body_weldid[body] != 0 and m.body_mocapid[body] < 0:
        return None  # moves with a joint: may tilt
    axes = [k for k in range(3) if abs(xmat[2, k]) > 1.0 - 1e-9]
    kind = _KINDS[int(m.geom_type[g])]
    if kind in ("box", "plane") and axes:
        return axes[0]
    if kind == "cylinder" and 2 in axes:
        return 2
    return None


def _auto_reduce(n_columns: int) -> str:
    """Fastest column reduction measured per backend (benchmarks/render.py).

    On XLA:CPU the unrolled chain wins with few prisms (room10: 9) and the packed reduction
    with many (house: 17); on accelerators a reduction kernel computes the candidates on the
    fly, so the carried (variadic) reduction is the default there.
    """
    if jax.default_backend() == "cpu":
        return "unrolled" if n_columns <= 12 else "packed"
    return "variadic"


def make_caster_spec(
    m: mujoco.MjModel,
    exclude_geoms: Sequence[int] = (),
    group_mask: Sequence[bool] | None = None,
    include_invisible: bool = False,
    column_reduce: str = "auto",
) -> CasterSpec:
    """Select the geoms a caster sees and sort them by type (host side, once).

    Args:
        m: the C model (static facts: types, groups, colours, which bodies move).
        exclude_geoms: geom ids never hit (e.g. the robot's own subtree).
        group_mask: per geom group 0..5, whether it is seen (``mj_ray``'s ``geomgroup``); groups
            outside 0..5 are clamped as in ``mj_ray``. ``None`` sees every group.
        include_invisible: also hit geoms whose alpha is 0 (``mj_ray`` never does).
        column_reduce: see :class:`CasterSpec`; ``"auto"`` picks by backend and scene
            (:func:`_auto_reduce`).

    Returns:
        The :class:`CasterSpec`.

    Raises:
        UnsupportedGeomError: a selected geom is a mesh, height field or sdf.
    """
    if column_reduce not in (*_REDUCERS, "auto"):
        raise ValueError(f"column_reduce must be one of {_REDUCERS}, got {column_reduce!r}")
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    excl = set(int(g) for g in exclude_geoms)
    by_kind: dict[str, list[int]] = {k: [] for k in _KINDS.values()}
    fallback: dict[str, list[int]] = {k: [] for k in _KINDS.values()}
    cols: list[tuple[int, int, int]] = []  # (is_cylinder, id, vertical axis)
    rows: list[int] = []
    for g in range(m.ngeom):
        grp = min(5, max(0, int(m.geom_group[g])))
        if g in excl or (group_mask is not None and not group_mask[grp]):
            continue
        if not include_invisible and not _visible(m, g):
            continue
        t = int(m.geom_type[g])
        if t not in _KINDS:
            name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or f"#{g}"
            raise UnsupportedGeomError(
                f"geom '{name}' has type {mujoco.mjtGeom(t).name}; the ray caster supports "
                f"{', '.join(_KINDS.values())} (exclude it or give the sensor a group mask)"
            )
        by_kind[_KINDS[t]].append(g)
        axis = _vertical_axis(m, d.geom_xmat[g].reshape(3, 3), g)
        if _KINDS[t] == "plane":
            row = axis == 2 and (m.geom_size[g, :2] <= 0).all()  # infinite and horizontal
            (rows if row else fallback["plane"]).append(g)
        elif axis is None:
            fallback[_KINDS[t]].append(g)
        else:
            cols.append((int(_KINDS[t] == "cylinder"), g, axis))
    cols.sort()
    if column_reduce == "auto":
        column_reduce = _auto_reduce(len(cols))
    pack = lambda dct: tuple((k, tuple(v)) for k, v in dct.items() if v)  # noqa: E731
    return CasterSpec(
        groups=pack(by_kind),
        column_ids=tuple(c[1] for c in cols),
        column_axis=tuple(c[2] for c in cols),
        n_column_boxes=sum(1 for c in cols if c[0] == 0),
        row_planes=tuple(rows),
        fallback=pack(fallback),
        column_reduce=column_reduce,
    )


# ---------------------------------------------------------------------------------------------
# Primitive tests. Points and vectors are tuples of three arrays [R, G] in the geom's local
# frame: solving there keeps float32 exact enough (no large world coordinates cancel).


def _to_local(o: Array, v: Array, pos: Array, mat: Array):
    """World rays ``o, v`` [R, 3] into the frames of geoms ``pos`` [G, 3], ``mat`` [G, 3, 3]."""
    dif = [o[:, None, j] - pos[None, :, j] for j in range(3)]  # subtract first: no cancellation
    vec = [v[:, None, j] for j in range(3)]
    lp = tuple(sum(dif[j] * mat[None, :, j, k] for j in range(3)) for k in range(3))
    lv = tuple(sum(vec[j] * mat[None, :, j, k] for j in range(3)) for k in range(3))
    return lp, lv


def _roots(p, v, r2):
    """Roots of ``|p + t v|^2 = r2`` (any number of components), stable in float32.

    The closest approach ``t0`` is found first; the discriminant then only involves the small
    perpendicular offset, not the difference of two large squares.
    """
    a = sum(vi * vi for vi in v)
    ok_a = a > _MINVAL
    a_s = jnp.where(ok_a, a, 1.0)
    t0 = -sum(pi * vi for pi, vi in zip(p, v, strict=True)) / a_s
    q = sum((pi + t0 * vi) ** 2 for pi, vi in zip(p, v, strict=True))
    disc = (r2 - q) / a_s
    ok = ok_a & (disc >= 0.0)
    s = jnp.sqrt(jnp.where(ok, disc, 0.0))
    return t0 - s, t0 + s, ok


def _first(t1, t2, ok):
    """Smallest non-negative of two roots, inf when neither is."""
    return jnp.where(ok & (t1 >= 0), t1, jnp.where(ok & (t2 >= 0), t2, _INF))


def _slab(p, v, s):
    """Interval of ``t`` with ``|p + t v| <= s``; empty is ``(inf, -inf)``. Never NaN."""
    par = jnp.abs(v) <= _MINVAL
    inv = 1.0 / jnp.where(par, 1.0, v)
    t1, t2 = (-s - p) * inv, (s - p) * inv
    inside = jnp.abs(p) <= s
    lo = jnp.where(par, jnp.where(inside, -_INF, _INF), jnp.minimum(t1, t2))
    hi = jnp.where(par, jnp.where(inside, _INF, -_INF), jnp.maximum(t1, t2))
    return lo, hi


def _t_plane(lp, lv, s):
    down = lv[2] < -_MINVAL  # front face only
    t = -lp[2] / jnp.where(down, lv[2], -1.0)
    x, y = lp[0] + t * lv[0], lp[1] + t * lv[1]
    inside = ((s[0] <= 0) | (jnp.abs(x) <= s[0])) & ((s[1] <= 0) | (jnp.abs(y) <= s[1]))
    return jnp.where(down & (t >= 0) & inside, t, _INF)


def _t_sphere(lp, lv, s):
    return _first(*_roots(lp, lv, s[0] * s[0]))


def _t_ellipsoid(lp, lv, s):
    p = tuple(pi / si for pi, si in zip(lp, s, strict=True))
    v = tuple(vi / si for vi, si in zip(lv, s, strict=True))
    return _first(*_roots(p, v, 1.0))


def _t_box(lp, lv, s):
    ivs = [_slab(lp[k], lv[k], s[k]) for k in range(3)]
    lo = jnp.maximum(jnp.maximum(ivs[0][0], ivs[1][0]), ivs[2][0])
    hi = jnp.minimum(jnp.minimum(ivs[0][1], ivs[1][1]), ivs[2][1])
    return jnp.where((lo <= hi) & (hi >= 0), jnp.where(lo >= 0, lo, hi), _INF)


def _t_side(lp, lv, r, h):
    """Round side of a z-axis cylinder: first non-negative root, kept if within height."""
    t = _first(*_roots(lp[:2], lv[:2], r * r))
    z = lp[2] + jnp.where(jnp.isfinite(t), t, 0.0) * lv[2]
    return jnp.where(jnp.abs(z) <= h, t, _INF)


def _t_cylinder(lp, lv, s):
    r, h = s[0], s[1]
    best = _t_side(lp, lv, r, h)
    nz = jnp.abs(lv[2]) > _MINVAL
    vz = jnp.where(nz, lv[2], 1.0)
    for side in (-1.0, 1.0):
        t = (side * h - lp[2]) / vz
        x, y = lp[0] + t * lv[0], lp[1] + t * lv[1]
        ok = nz & (t >= 0) & (x * x + y * y <= r * r)
        best = jnp.where(ok, jnp.minimum(best, t), best)
    return best


def _t_capsule(lp, lv, s):
    r, h = s[0], s[1]
    best = _t_side(lp, lv, r, h)
    for side in (-1.0, 1.0):  # hemispherical caps: both roots count (an inside origin exits)
        p = (lp[0], lp[1], lp[2] - side * h)
        t1, t2, ok = _roots(p, lv, r * r)
        for t in (t1, t2):
            z = lp[2] + t * lv[2]
            good = ok & (t >= 0) & (side * z >= h)
            best = jnp.where(good, jnp.minimum(best, t), best)
    return best


_INTERSECT = {
    "plane": _t_plane,
    "sphere": _t_sphere,
    "ellipsoid": _t_ellipsoid,
    "box": _t_box,
    "cylinder": _t_cylinder,
    "capsule": _t_capsule,
}


def _safe_unit(n):
    norm = jnp.sqrt(sum(c * c for c in n))
    return tuple(c / jnp.maximum(norm, 1e-12) for c in n)


def _normal_local(kind: str, p, s):
    """Outward normal at local surface point ``p`` (tuples of [R] arrays; sizes ``s``)."""
    one, zero = jnp.ones_like(p[0]), jnp.zeros_like(p[0])
    if kind == "plane":
        return zero, zero, one
    if kind == "sphere":
        return _safe_unit(p)
    if kind == "ellipsoid":
        return _safe_unit(tuple(pi / (si * si) for pi, si in zip(p, s, strict=True)))
    if kind == "box":  # the face the point is closest to, relative to the box size
        rel = [jnp.abs(pi) / si for pi, si in zip(p, s, strict=True)]
        is_x = (rel[0] >= rel[1]) & (rel[0] >= rel[2])
        is_y = ~is_x & (rel[1] >= rel[2])
        pick = (is_x, is_y, ~is_x & ~is_y)
        return tuple(jnp.where(pick[i], jnp.sign(p[i]) + (p[i] == 0), 0.0) for i in range(3))
    if kind == "cylinder":
        rho = jnp.sqrt(p[0] * p[0] + p[1] * p[1])
        cap = jnp.abs(jnp.abs(p[2]) - s[1]) < jnp.abs(rho - s[0])
        side = _safe_unit((p[0], p[1], zero))
        zs = jnp.sign(p[2]) + (p[2] == 0)
        return tuple(jnp.where(cap, c, sc) for c, sc in zip((zero, zero, zs), side, strict=True))
    if kind == "capsule":
        return _safe_unit((p[0], p[1], p[2] - jnp.clip(p[2], -s[1], s[1])))
    raise AssertionError(kind)


def _winner_normal(kind: str, pos, mat, size, hit_pt):
    """World normal at world points ``hit_pt`` [R, 3] on winners with ``pos``/``mat``/``size``."""
    dif = hit_pt - pos
    p = tuple(sum(dif[:, j] * mat[:, j, k] for j in range(3)) for k in range(3))
    s = tuple(size[:, k] for k in range(3))
    n = _normal_local(kind, p, s)
    return sum(mat[:, :, k] * n[k][:, None] for k in range(3))


def _cast_group(kind, ids, model, data, o, v):
    """Nearest hit of rays ``o, v`` [R, 3] among geoms ``ids`` of one type: (t, geom, normal)."""
    idx = np.asarray(ids, np.int32)
    pos, mat, size = data.geom_xpos[idx], data.geom_xmat[idx], model.geom_size[idx]
    lp, lv = _to_local(o, v, pos, mat)
    t = _INTERSECT[kind](lp, lv, tuple(size[None, :, k] for k in range(3)))  # [R, G]
    k = jnp.argmin(t, axis=1)
    tmin = jnp.min(t, axis=1)
    hit = jnp.isfinite(tmin)
    pt = o + jnp.where(hit, tmin, 0.0)[:, None] * v
    n = _winner_normal(kind, pos[k], mat[k], size[k], pt)
    return tmin, jnp.where(hit, jnp.asarray(idx)[k], -1), n


def _merge(best, cand):
    """Keep the nearer of two (t, geom, normal) hits; equal distances go to the lower id."""
    t0, g0, n0 = best
    t1, g1, n1 = cand
    better = (t1 < t0) | ((t1 == t0) & (g1 >= 0) & ((g0 < 0) | (g1 < g0)))
    return (
        jnp.where(better, t1, t0),
        jnp.where(better, g1, g0),
        jnp.where(better[:, None], n1, n0),
    )


def _finish(t, g, n, shape) -> Hits:
    hit = jnp.isfinite(t) & (g >= 0)
    return Hits(
        dist=jnp.where(hit, t, NO_HIT).reshape(shape),
        geom=jnp.where(hit, g, -1).astype(jnp.int32).reshape(shape),
        normal=jnp.where(hit[:, None], n, 0.0).reshape((*shape, 3)),
    )


def _cast_groups(groups, model, data, o, v):
    r = o.shape[0]
    best = (jnp.full((r,), _INF), jnp.full((r,), -1, jnp.int32), jnp.zeros((r, 3)))
    for kind, ids in groups:
        best = _merge(best, _cast_group(kind, ids, model, data, o, v))
    return best


def cast_rays(spec: CasterSpec, model: mjx.Model, data: mjx.Data, pnt: Array, vec: Array) -> Hits:
    """Exact cast of arbitrary rays against every geom of ``spec`` (one env).

    Args:
        spec: static geom selection from :func:`make_caster_spec`.
        model: MJX model (geom sizes).
        data: MJX data after kinematics (geom poses).
        pnt: ray origins ``[..., 3]`` (broadcast against ``vec``).
        vec: ray directions ``[..., 3]``; ``dist`` is in units of their length.

    Returns:
        :class:`Hits` with the rays' batch shape.
    """
    pnt, vec = jnp.broadcast_arrays(jnp.asarray(pnt, jnp.float32), jnp.asarray(vec, jnp.float32))
    shape = pnt.shape[:-1]
    o, v = pnt.reshape(-1, 3), vec.reshape(-1, 3)
    return _finish(*_cast_groups(spec.groups, model, data, o, v), shape)
