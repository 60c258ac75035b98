"""The fast 2.5-D ray-caster backend of *level* sensors (cameras and lidars of a flat robot).

Internal to :mod:`homing_jax.sensors`: the camera and the lidar choose it (and its reduction)
themselves; the public API is the sensors', not this one. The rays form a grid of horizontal
directions (columns) times vertical slopes (rows). Boxes and cylinders standing upright on
static or mocap bodies ("vertical prisms": walls, partitions, furniture, the target) are
intersected once per column in 2-D and per row in height and combined per pixel with a few
min/max operations; infinite horizontal planes (the floor) once per row; every other geom of the
spec falls back to the exact per-pixel test of :mod:`~homing_jax.sensors._primitives`. Same hits
as :func:`~homing_jax.sensors.raycast.cast_rays` up to float rounding (tested). Mocap prisms are
assumed to stay upright (tasks move and yaw the target, never tilt it).

:func:`cast_grid` (here) returns :class:`~homing_jax.sensors.raycast.Hits` (distance, geom,
normal); its per-pixel reduction is ``CasterSpec.column_reduce`` (a speed knob). The shading
casters that reduce to a distance and a payload instead of a normal are in
:mod:`~homing_jax.sensors._grid_shading`; both build on the per-column and per-row bounds here.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from mujoco import mjx

from homing_jax.sensors._primitives import INF, MINVAL, cast_groups, merge, roots, slab
from homing_jax.sensors.raycast import CasterSpec, Hits, _finish

Array = jax.Array


# The 2.5-D grid path of a level sensor. Per column w and prism g: the t interval inside the
# footprint [tin, tout] and the side normals at both ends; per row h and prism: the t interval
# inside the height range. A pixel's hit on g is the intersection of the two intervals.


def _box_footprints(spec: CasterSpec, pos, mat, size, dx, dy, hdir):
    nb = spec.n_column_boxes
    ax = np.asarray(spec.column_axis[:nb])
    rows = np.arange(nb)
    shape = (hdir.shape[0], nb)
    tin, tout = jnp.full(shape, -INF), jnp.full(shape, INF)
    nin, nout = jnp.zeros((*shape, 2)), jnp.zeros((*shape, 2))
    for off in (1, 2):  # the two horizontal local axes of each box
        a = (ax + off) % 3
        e = jnp.stack([mat[rows, 0, a], mat[rows, 1, a]], -1)  # world xy of that axis [G, 2]
        p = dx[:nb] * e[:, 0] + dy[:nb] * e[:, 1]
        v = hdir[:, 0:1] * e[None, :, 0] + hdir[:, 1:2] * e[None, :, 1]
        lo, hi = slab(p[None], v, size[rows, a][None])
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
    t1, t2, ok = roots(p, v, r * r)
    tin, tout = jnp.where(ok, t1, INF), jnp.where(ok, t2, -INF)
    nrm = [jnp.stack([p[0] + t * v[0], p[1] + t * v[1]], -1) / r[..., None] for t in (t1, t2)]
    return tin, tout, nrm[0], nrm[1]


def column_bounds(spec: CasterSpec, model, data, o, hdir, vslope):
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
    zlo, zhi = slab((o[2] - pos[:, 2])[None], vslope[:, None], size[np.arange(len(idx)), hz][None])
    cols = (tin.T, tout.T, jnp.moveaxis(nin, 1, 0), jnp.moveaxis(nout, 1, 0))  # [G, W(, 2)]
    return idx, cols, (zlo.T, zhi.T)


def _cast_columns(spec: CasterSpec, model, data, o, hdir, vslope):
    """Hits of the level grid on the vertical prisms: (t, geom, normal) [H * W]."""
    idx, cols, rows = column_bounds(spec, model, data, o, hdir, vslope)
    t, g, n = _nearest(idx, cols, rows, vslope, spec.column_reduce)
    return t.reshape(-1), g.reshape(-1), jnp.stack(n, -1).reshape(-1, 3)


def _prism_hit(tin, tout, nin, nout, zlo, zhi, v):
    """Hit ``t`` and outward normal of level rays on a prism, from its column and row bounds.

    All arguments broadcast elementwise (``nin``/``nout`` carry a trailing xy axis).
    """
    lo, hi = jnp.maximum(tin, zlo), jnp.minimum(tout, zhi)
    entry = lo >= 0  # outside: the entry point; inside: the exit, as mj_ray
    t = jnp.where((lo <= hi) & (hi >= 0), jnp.where(entry, jnp.where(lo > 0, lo, 0.0), hi), INF)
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
    return jnp.where((lo <= hi) & (hi >= 0), t, INF)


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
        init = (jnp.float32(INF), jnp.int32(g_n))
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


def row_planes(spec: CasterSpec, data, o, vslope):
    """Infinite horizontal planes, one intersection per row: ``(t [H], geom [H], normal z [H])``."""
    idx = np.asarray(spec.row_planes, np.int32)
    s = jnp.sign(data.geom_xmat[idx, 2, 2])  # +1: front face up
    lv = s[None, :] * vslope[:, None]  # [H, P]
    lp = s * (o[2] - data.geom_xpos[idx, 2])
    t = -lp[None] / jnp.where(lv < -MINVAL, lv, -1.0)
    t = jnp.where((lv < -MINVAL) & (t >= 0), t, INF)
    k = jnp.argmin(t, axis=1)
    tk = jnp.min(t, axis=1)
    return tk, jnp.where(jnp.isfinite(tk), jnp.asarray(idx)[k], -1), s[k]


def cast_row_planes(spec: CasterSpec, data, o, vslope, w: int):
    """Infinite horizontal planes: one intersection per row, [H * W]."""
    tk, g, s = row_planes(spec, data, o, vslope)
    n = jnp.stack([jnp.zeros_like(tk), jnp.zeros_like(tk), s], -1)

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
    best = (jnp.full((r,), INF), jnp.full((r,), -1, jnp.int32), jnp.zeros((r, 3)))
    if spec.column_ids:
        best = _cast_columns(spec, model, data, o, hdir, vslope)
    if spec.row_planes:
        best = merge(best, cast_row_planes(spec, data, o, vslope, nw))
    if spec.fallback:
        best = merge(best, fallback_hits(spec, model, data, o, hdir, vslope))
    return _finish(*best, (nh, nw))


def fallback_hits(spec: CasterSpec, model, data, o, hdir, vslope):
    """Exact per-pixel hits ``(t, geom, normal)`` [H * W] on the geoms the grid path cannot
    take (``spec.fallback``)."""
    v = jnp.stack(jnp.broadcast_arrays(hdir[None, :, 0], hdir[None, :, 1], vslope[:, None]), -1)
    ob = jnp.broadcast_to(o, (v.shape[0] * v.shape[1], 3))
    return cast_groups(spec.fallback, model, data, ob, v.reshape(-1, 3))


def pixel_candidate(tin, tout, zlo, zhi):
    """One prism's hit on every pixel from its column bounds [W] and row bounds [H].

    Returns ``(ok, t, entry, side)`` [H, W]: a hit at all; its ``t`` (valid where ``ok``; the
    entry point from outside, the exit from inside, as mj_ray); entered from outside; through
    a side face (else through a cap).
    """
    ti, to, zl, zh = tin[None], tout[None], zlo[:, None], zhi[:, None]
    lo, hi = jnp.maximum(ti, zl), jnp.minimum(to, zh)
    entry = lo >= 0
    ok = (lo <= hi) & (hi >= 0)
    t = jnp.abs(jnp.where(entry, lo, hi))  # abs: -0.0 -> 0.0
    return ok, t, entry, jnp.where(entry, ti >= zl, to <= zh)
