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

Two casters share the primitive tests. :func:`cast_rays` is exact for arbitrary rays: every ray
is tested against every selected geom as dense ``[rays, geoms]`` array math per geom type, then
min-reduced. :func:`cast_grid` is the fast 2.5-D path of a *level* sensor (cameras and lidars of
a flat robot): the rays form a grid of horizontal directions (columns) times vertical slopes
(rows). Boxes and cylinders standing upright on static or mocap bodies ("vertical prisms":
walls, partitions, furniture, the target) are intersected once per column in 2-D and per row
in height, and combined per pixel with a few min/max operations; infinite horizontal planes
(the floor) once per row; every other geom (finite or tilted planes, spheres, capsules,
ellipsoids, tilted boxes, geoms on jointed bodies) falls back to the exact per-pixel test. Both
give the same hits up to float rounding (tested). Mocap prisms are assumed to stay upright
(tasks move and yaw the target, never tilt it).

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
            is a speed knob for ``benchmarks/render.py`` on accelerators.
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


# ---------------------------------------------------------------------------------------------
# The 2.5-D grid path of a level sensor. Per column w and prism g: the t interval inside the
# footprint [tin, tout] and the side normals at both ends; per row h and prism: the t interval
# inside the height range. A pixel's hit on g is the intersection of the two intervals.


def _box_footprints(spec: CasterSpec, pos, mat, size, dx, dy, hdir):
    nb = spec.n_column_boxes
    ax = np.asarray(spec.column_axis[:nb])
    rows = np.arange(nb)
    shape = (hdir.shape[0], nb)
    tin, tout = jnp.full(shape, -_INF), jnp.full(shape, _INF)
    nin, nout = jnp.zeros((*shape, 2)), jnp.zeros((*shape, 2))
    for off in (1, 2):  # the two horizontal local axes of each box
        a = (ax + off) % 3
        e = jnp.stack([mat[rows, 0, a], mat[rows, 1, a]], -1)  # world xy of that axis [G, 2]
        p = dx[:nb] * e[:, 0] + dy[:nb] * e[:, 1]
        v = hdir[:, 0:1] * e[None, :, 0] + hdir[:, 1:2] * e[None, :, 1]
        lo, hi = _slab(p[None], v, size[rows, a][None])
        face = jnp.sign(v)[..., None] * e[None]  # the slab is entered through -face
        nin = jnp.where((lo > tin)[..., None], -face, nin)
        nout = jnp.where((hi < tout)[..., None], face, nout)
        tin, tout = jnp.maximum(tin, lo), jnp.minimum(tout, hi)
    return tin, tout, nin, nout


def _cyl_footprints(spec: CasterSpec, size, dx, dy, hdir):
    nb = spec.n_column_boxes
    p = (dx[None, nb:], dy[None, nb:])
    v = (hdir[:, 0:1], hdir[:, 1:2])
    r = size[None, nb:, 0]
    t1, t2, ok = _roots(p, v, r * r)
    tin, tout = jnp.where(ok, t1, _INF), jnp.where(ok, t2, -_INF)
    nrm = [jnp.stack([p[0] + t * v[0], p[1] + t * v[1]], -1) / r[..., None] for t in (t1, t2)]
    return tin, tout, nrm[0], nrm[1]


def _column_bounds(spec: CasterSpec, model, data, o, hdir, vslope):
    """Per-column ``(tin, tout, nin, nout)`` [G, W(, 2)] and per-row ``(zlo, zhi)`` [G, H]."""
    idx = np.asarray(spec.column_ids, np.int32)
    nb = spec.n_column_boxes
    pos, mat, size = data.geom_xpos[idx], data.geom_xmat[idx], model.geom_size[idx]
    dx, dy = o[0] - pos[:, 0], o[1] - pos[:, 1]
    parts = []
    if nb:
        parts.append(_box_footprints(spec, pos, mat, size, dx, dy, hdir))
    if len(idx) > nb:
        parts.append(_cyl_footprints(spec, size, dx, dy, hdir))
    tin, tout, nin, nout = (jnp.concatenate(x, 1) for x in zip(*parts, strict=True))
    # vertical half-extent: the box's vertical axis, a cylinder's half-height (size[1])
    hz = np.asarray(spec.column_axis[:nb] + (1,) * (len(idx) - nb))
    zlo, zhi = _slab((o[2] - pos[:, 2])[None], vslope[:, None], size[np.arange(len(idx)), hz][None])
    cols = (tin.T, tout.T, jnp.moveaxis(nin, 1, 0), jnp.moveaxis(nout, 1, 0))  # [G, W(, 2)]
    return idx, cols, (zlo.T, zhi.T)


def _cast_columns(spec: CasterSpec, model, data, o, hdir, vslope):
    """Hits of the level grid on the vertical prisms: (t, geom, normal) [H * W]."""
    idx, cols, rows = _column_bounds(spec, model, data, o, hdir, vslope)
    t, g, n = _nearest(idx, cols, rows, vslope, spec.column_reduce)
    return t.reshape(-1), g.reshape(-1), jnp.stack(n, -1).reshape(-1, 3)


def _prism_hit(tin, tout, nin, nout, zlo, zhi, v):
    """Hit ``t`` and outward normal of level rays on a prism, from its column and row bounds.

    All arguments broadcast elementwise (``nin``/``nout`` carry a trailing xy axis).
    """
    lo, hi = jnp.maximum(tin, zlo), jnp.minimum(tout, zhi)
    entry = lo >= 0  # outside: the entry point; inside: the exit, as mj_ray
    t = jnp.where((lo <= hi) & (hi >= 0), jnp.where(entry, jnp.where(lo > 0, lo, 0.0), hi), _INF)
    side = jnp.where(entry, tin >= zlo, tout <= zhi)  # else through a cap
    top = jnp.where(entry, v < 0, v > 0)
    ns = [jnp.where(entry, nin[..., c], nout[..., c]) for c in (0, 1)]
    n = (
        jnp.where(side, ns[0], 0.0),
        jnp.where(side, ns[1], 0.0),
        jnp.where(side, 0.0, jnp.where(top, 1.0, -1.0)),
    )
    return t, n


def _candidates(cols, rows, vslope):
    """Hit ``t`` of every prism on every pixel, ``[G, H, W]`` (fused into its consumer)."""
    tin, tout = (c[:, None] for c in cols[:2])  # [G, 1, W]
    zlo, zhi = (r[:, :, None] for r in rows)  # [G, H, 1]
    lo, hi = jnp.maximum(tin, zlo), jnp.minimum(tout, zhi)
    t = jnp.abs(jnp.where(lo >= 0, lo, hi))  # abs: -0.0 -> 0.0 (it would lead an int32 min)
    return jnp.where((lo <= hi) & (hi >= 0), t, _INF)


def _winner_index(cols, rows, vslope, how: str):
    """Index (into the column prisms) of the nearest prism per pixel, [H, W].

    Only the winner's index is carried through the reduction; its exact ``t`` and normal are
    recomputed from its gathered bounds afterwards (:func:`_nearest`), which keeps the per
    prism work per pixel to a few min/max/select operations.
    """
    t_all = _candidates(cols, rows, vslope)
    g_n = t_all.shape[0]
    if how == "packed":
        # the bit pattern of t >= 0 is monotonic as int32; its low bits carry the index, so one
        # integer min yields the winner (distances within 2**bits ulps tie to the lower index)
        mask = (1 << max(1, (g_n - 1).bit_length())) - 1
        key = jax.lax.bitcast_convert_type(t_all, jnp.int32) & ~mask
        key = key | jnp.arange(g_n, dtype=jnp.int32)[:, None, None]
        return jnp.min(key, axis=0) & mask
    if how == "variadic":
        kk = jnp.broadcast_to(jnp.arange(g_n, dtype=jnp.int32)[:, None, None], t_all.shape)
        init = (jnp.float32(_INF), jnp.int32(g_n))
        return jax.lax.reduce((t_all, kk), init, _pick, (0,))[1]
    best_t, best_k = t_all[0], jnp.zeros(t_all.shape[1:], jnp.int32)
    for i in range(1, g_n):  # static unroll: one elementwise chain, nothing materialised
        closer = t_all[i] < best_t  # strict: ties stay with the lower index
        best_t, best_k = jnp.where(closer, t_all[i], best_t), jnp.where(closer, i, best_k)
    return best_k


def _nearest(idx, cols, rows, vslope, how: str):
    """Nearest prism per pixel: ``(t [H, W], geom [H, W], normal (3 x [H, W]))``."""
    k = jnp.minimum(_winner_index(cols, rows, vslope, how), len(idx) - 1)
    h, w = k.shape
    wi, hi_ = jnp.arange(w)[None, :], jnp.arange(h)[:, None]
    tin_k, tout_k, nin_k, nout_k = (c[k, wi] for c in cols)
    zlo_k, zhi_k = (r[k, hi_] for r in rows)
    t, n = _prism_hit(tin_k, tout_k, nin_k, nout_k, zlo_k, zhi_k, vslope[:, None])
    return t, jnp.where(jnp.isfinite(t), jnp.asarray(idx)[k], -1), n


def _pick(a, b):
    """Reducer: the nearer of two (t, geom, ...) candidates; ties go to the lower geom id."""
    take_a = (a[0] < b[0]) | ((a[0] == b[0]) & (a[1] <= b[1]))
    return tuple(jnp.where(take_a, x, y) for x, y in zip(a, b, strict=True))


def _cast_row_planes(spec: CasterSpec, data, o, vslope, w: int):
    """Infinite horizontal planes: one intersection per row, [H * W]."""
    idx = np.asarray(spec.row_planes, np.int32)
    s = jnp.sign(data.geom_xmat[idx, 2, 2])  # +1: front face up
    lv = s[None, :] * vslope[:, None]  # [H, P]
    lp = s * (o[2] - data.geom_xpos[idx, 2])
    t = -lp[None] / jnp.where(lv < -_MINVAL, lv, -1.0)
    t = jnp.where((lv < -_MINVAL) & (t >= 0), t, _INF)
    k = jnp.argmin(t, axis=1)
    tk = jnp.min(t, axis=1)
    g = jnp.where(jnp.isfinite(tk), jnp.asarray(idx)[k], -1)
    n = jnp.stack([jnp.zeros_like(tk), jnp.zeros_like(tk), s[k]], -1)

    def rep(x):  # the row's value for every column
        return jnp.broadcast_to(x[:, None], (x.shape[0], w, *x.shape[1:])).reshape(-1, *x.shape[1:])

    return rep(tk), rep(g), rep(n)


def cast_grid(
    spec: CasterSpec, model: mjx.Model, data: mjx.Data, pnt: Array, hdir: Array, vslope: Array
) -> Hits:
    """Fast cast of the level ray grid ``pnt + t * (hdir[w, 0], hdir[w, 1], vslope[h])``.

    Column ``w`` shares the horizontal direction ``hdir[w]``, row ``h`` the vertical slope
    ``vslope[h]`` (z rise per unit of ``t``), so ``t`` is the horizontal distance in units of
    ``|hdir|`` -- the z-depth of a level pinhole camera whose ``hdir`` have unit forward part.
    Vertical prisms are cast per column and row, infinite horizontal planes per row, every
    other geom of ``spec`` per pixel.

    Args:
        spec: static geom selection.
        model: MJX model; data: MJX data after kinematics.
        pnt: the sensor origin [3].
        hdir: horizontal directions [W, 2]; vslope: slopes [H].

    Returns:
        :class:`Hits` of shape [H, W], equal to :func:`cast_rays` on the same rays up to
        float rounding.
    """
    o = jnp.asarray(pnt, jnp.float32)
    hdir, vslope = jnp.asarray(hdir, jnp.float32), jnp.asarray(vslope, jnp.float32)
    nh, nw = vslope.shape[0], hdir.shape[0]
    r = nh * nw
    best = (jnp.full((r,), _INF), jnp.full((r,), -1, jnp.int32), jnp.zeros((r, 3)))
    if spec.column_ids:
        best = _cast_columns(spec, model, data, o, hdir, vslope)
    if spec.row_planes:
        best = _merge(best, _cast_row_planes(spec, data, o, vslope, nw))
    if spec.fallback:
        v = jnp.stack(jnp.broadcast_arrays(hdir[None, :, 0], hdir[None, :, 1], vslope[:, None]), -1)
        ob = jnp.broadcast_to(o, (r, 3))
        best = _merge(best, _cast_groups(spec.fallback, model, data, ob, v.reshape(r, 3)))
    return _finish(*best, (nh, nw))


def _lambert(n, light) -> Array:
    """``max(0, -n . light)`` of normals given as a tuple of components."""
    return jnp.maximum(0.0, -sum(c * float(lc) for c, lc in zip(n, light, strict=False)))


def cast_grid_lit(
    spec: CasterSpec,
    model: mjx.Model,
    data: mjx.Data,
    pnt: Array,
    hdir: Array,
    vslope: Array,
    light: Sequence[float],
) -> tuple[Array, Array, Array]:
    """:func:`cast_grid` for shading: ``(dist, geom, lambert)`` [H, W], no normals.

    ``lambert = max(0, -normal . light)`` of the hit (``light``: unit direction the light
    travels), 0 with no hit; ``dist`` and ``geom`` follow :class:`Hits`. The prisms are reduced
    by one running minimum (a static loop over geoms) that carries the distance, the geom and
    its lambert term, looked up from per-column side tables and per-geom cap constants, so no
    per-pixel normal is formed and nothing is gathered per pixel. Same hits as
    :func:`cast_grid` (tested).
    """
    light = np.asarray(light, np.float32)
    o = jnp.asarray(pnt, jnp.float32)
    hdir, vslope = jnp.asarray(hdir, jnp.float32), jnp.asarray(vslope, jnp.float32)
    nh, nw = vslope.shape[0], hdir.shape[0]
    t = jnp.full((nh, nw), _INF)
    g = jnp.full((nh, nw), -1, jnp.int32)
    lam = jnp.zeros((nh, nw))
    if spec.column_ids:
        idx, (tin, tout, nin, nout), (zlo, zhi) = _column_bounds(spec, model, data, o, hdir, vslope)
        lam_in, lam_out = (_lambert((n[..., 0], n[..., 1]), light[:2]) for n in (nin, nout))
        lam_top, lam_bot = max(0.0, -float(light[2])), max(0.0, float(light[2]))
        v = vslope[:, None]
        down, up = v < 0, v > 0
        for i in range(len(idx)):  # static unroll: one elementwise chain
            ti, to, zl, zh = tin[i][None], tout[i][None], zlo[i][:, None], zhi[i][:, None]
            lo, hi = jnp.maximum(ti, zl), jnp.minimum(to, zh)
            entry = lo >= 0
            ok = (lo <= hi) & (hi >= 0)
            t_i = jnp.where(ok, jnp.abs(jnp.where(entry, lo, hi)), _INF)
            side = jnp.where(entry, ti >= zl, to <= zh)
            top = jnp.where(entry, down, up)
            l_side = jnp.where(entry, lam_in[i][None], lam_out[i][None])
            l_i = jnp.where(side, l_side, jnp.where(top, lam_top, lam_bot))
            closer = t_i < t  # strict: ties stay with the earlier (lower) column geom
            t, g, lam = (
                jnp.where(closer, t_i, t),
                jnp.where(closer, int(idx[i]), g),
                jnp.where(closer, l_i, lam),
            )
        g = jnp.where(jnp.isfinite(t), g, -1)
    best = (t.reshape(-1), g.reshape(-1), lam.reshape(-1))
    if spec.row_planes:
        tr, gr, nr = _cast_row_planes(spec, data, o, vslope, nw)
        best = _merge_lit(best, (tr, gr, _lambert((nr[:, 2],), light[2:])))
    if spec.fallback:
        vv = jnp.stack(
            jnp.broadcast_arrays(hdir[None, :, 0], hdir[None, :, 1], vslope[:, None]), -1
        )
        ob = jnp.broadcast_to(o, (nh * nw, 3))
        tf, gf, nf = _cast_groups(spec.fallback, model, data, ob, vv.reshape(-1, 3))
        best = _merge_lit(best, (tf, gf, _lambert(tuple(nf[:, k] for k in range(3)), light)))
    t, g, lam = best
    hit = jnp.isfinite(t) & (g >= 0)
    shape = (nh, nw)
    return (
        jnp.where(hit, t, NO_HIT).reshape(shape),
        jnp.where(hit, g, -1).astype(jnp.int32).reshape(shape),
        jnp.where(hit, lam, 0.0).reshape(shape),
    )


def _merge_lit(best, cand):
    """:func:`_merge` for (t, geom, scalar) triples."""
    t0, g0, l0 = best
    t1, g1, l1 = cand
    better = (t1 < t0) | ((t1 == t0) & (g1 >= 0) & ((g0 < 0) | (g1 < g0)))
    return jnp.where(better, t1, t0), jnp.where(better, g1, g0), jnp.where(better, l1, l0)
