"""The fast 2.5-D ray caster of *level* sensors (cameras and lidars of a flat robot).

The rays form a grid of horizontal directions (columns) times vertical slopes (rows). Boxes and
cylinders standing upright on static or mocap bodies ("vertical prisms": walls, partitions,
furniture, the target) are intersected once per column in 2-D and per row in height and
combined per pixel with a few min/max operations; infinite horizontal planes (the floor) once
per row; every other geom of the spec falls back to the exact per-pixel test of
:mod:`homing_jax.sensors.raycast`. Same hits as :func:`~homing_jax.sensors.raycast.cast_rays`
up to float rounding (tested). Mocap prisms are assumed to stay upright (tasks move and yaw the
target, never tilt it).

* :func:`cast_grid` returns :class:`~homing_jax.sensors.raycast.Hits` (distance, geom, normal);
  its per-pixel reduction is ``CasterSpec.column_reduce`` (a speed knob).
* :func:`cast_grid_lit` returns (distance, geom, lambert term) for shading cameras: one running
  minimum carrying that payload, with no per-pixel normal and no per-pixel gather.
* :func:`cast_grid_coded` returns the same by one integer minimum over face-coded keys and one
  table lookup per pixel (faster on GPUs, slower on XLA:CPU).
* :func:`cast_grid_payload` reduces to (distance, caller's payload) by one integer minimum
  (the packed grey DQN frame, the lidar).
"""

from __future__ import annotations

from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np
from mujoco import mjx

from homing_jax.sensors.raycast import (
    _INF,
    _MINVAL,
    NO_HIT,
    CasterSpec,
    Hits,
    _cast_groups,
    _finish,
    _merge,
    _roots,
    _slab,
)

Array = jax.Array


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


def _row_planes(spec: CasterSpec, data, o, vslope):
    """Infinite horizontal planes, one intersection per row: ``(t [H], geom [H], normal z [H])``."""
    idx = np.asarray(spec.row_planes, np.int32)
    s = jnp.sign(data.geom_xmat[idx, 2, 2])  # +1: front face up
    lv = s[None, :] * vslope[:, None]  # [H, P]
    lp = s * (o[2] - data.geom_xpos[idx, 2])
    t = -lp[None] / jnp.where(lv < -_MINVAL, lv, -1.0)
    t = jnp.where((lv < -_MINVAL) & (t >= 0), t, _INF)
    k = jnp.argmin(t, axis=1)
    tk = jnp.min(t, axis=1)
    return tk, jnp.where(jnp.isfinite(tk), jnp.asarray(idx)[k], -1), s[k]


def _cast_row_planes(spec: CasterSpec, data, o, vslope, w: int):
    """Infinite horizontal planes: one intersection per row, [H * W]."""
    tk, g, s = _row_planes(spec, data, o, vslope)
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
    best = (jnp.full((r,), _INF), jnp.full((r,), -1, jnp.int32), jnp.zeros((r, 3)))
    if spec.column_ids:
        best = _cast_columns(spec, model, data, o, hdir, vslope)
    if spec.row_planes:
        best = _merge(best, _cast_row_planes(spec, data, o, vslope, nw))
    if spec.fallback:
        best = _merge(best, _fallback_hits(spec, model, data, o, hdir, vslope))
    return _finish(*best, (nh, nw))


def _fallback_hits(spec: CasterSpec, model, data, o, hdir, vslope):
    """Exact per-pixel hits ``(t, geom, normal)`` [H * W] on the geoms the grid path cannot
    take (``spec.fallback``)."""
    v = jnp.stack(jnp.broadcast_arrays(hdir[None, :, 0], hdir[None, :, 1], vslope[:, None]), -1)
    ob = jnp.broadcast_to(o, (v.shape[0] * v.shape[1], 3))
    return _cast_groups(spec.fallback, model, data, ob, v.reshape(-1, 3))


def _pixel_candidate(tin, tout, zlo, zhi):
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


def _lambert(n, light) -> Array:
    """``max(0, -n . light)`` of normals given as a tuple of components."""
    return jnp.maximum(0.0, -sum(c * float(lc) for c, lc in zip(n, light, strict=False)))


def _side_lamberts(n, light) -> Array:
    """Lambert terms [G, W] of the side faces with horizontal normals ``n`` [G, W, 2]."""
    return _lambert((n[..., 0], n[..., 1]), light[:2])


def _cap_lamberts(light) -> tuple[float, float]:
    """Lambert terms of every prism's top and bottom caps (normals +z and -z)."""
    return max(0.0, -float(light[2])), max(0.0, float(light[2]))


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
        lam_in, lam_out = (_side_lamberts(n, light) for n in (nin, nout))
        lam_top, lam_bot = _cap_lamberts(light)
        v = vslope[:, None]
        down, up = v < 0, v > 0
        for i in range(len(idx)):  # static unroll: one elementwise chain
            ok, t_i, entry, side = _pixel_candidate(tin[i], tout[i], zlo[i], zhi[i])
            t_i = jnp.where(ok, t_i, _INF)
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
        tf, gf, nf = _fallback_hits(spec, model, data, o, hdir, vslope)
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


_KEY_NONE = 0x7FFFFFFF  # above the key of every finite distance


def _pack(t: Array, payload: Array, mask: int) -> Array:
    """Sort key of a hit: the bits of ``t >= 0`` (monotonic as int32) with the low ``mask``
    bits replaced by ``payload``."""
    return (jax.lax.bitcast_convert_type(t, jnp.int32) & ~mask) | payload


def cast_grid_payload(
    spec: CasterSpec,
    model: mjx.Model,
    data: mjx.Data,
    pnt: Array,
    hdir: Array,
    vslope: Array,
    light: Sequence[float] | None = None,
    payload_of=None,
    bits: int = 0,
) -> tuple[Array, Array, Array]:
    """The level grid reduced to ``(dist, payload, hit)`` [H, W] by one integer minimum.

    Every candidate hit becomes one int32 key: the bit pattern of its distance (monotonic for
    ``t >= 0``) with the low ``bits`` bits replaced by a payload the caller computes from the
    hit geom and its lambert term, ``payload_of(geom, lam) -> int32 in [0, 2**bits)`` (called on
    per-column and per-geom tables, once per fallback hit; ``geom`` may be -1 there, masked).
    The nearest hit is then the minimum key: a single running ``jnp.minimum`` over the prisms,
    one value carried per pixel, which XLA fuses into one elementwise kernel with the payload
    already resolved (a shading camera needs no per-pixel gather or second pass).

    The price is precision: distances are compared with ``bits`` fewer mantissa bits
    (relative ``2**(bits - 23)``; 6e-5 for 9 bits), so of two surfaces closer together than
    that the one with the lower payload wins, and ``dist`` is rounded down by as much. Use
    :func:`cast_grid_lit` where exact depth matters.

    Args:
        spec, model, data, pnt, hdir, vslope: as :func:`cast_grid`.
        light: the direction the light travels (unit), for the lambert term.
        payload_of: ``(geom, lam) -> payload`` (jnp, elementwise, broadcasting); ``None``
            with ``bits=0``: distances only, exact (a lidar).
        bits: payload width, 0..16.

    Returns:
        ``dist`` (``NO_HIT`` with no hit), ``payload`` (0 with no hit), ``hit`` (bool).
    """
    if not 0 <= bits <= 16:
        raise ValueError(f"payload bits must be in 0..16, got {bits}")
    if (payload_of is None) != (bits == 0):
        raise ValueError("a payload needs bits > 0 (and bits > 0 a payload_of)")
    light = np.asarray(light if light is not None else (0.0, 0.0, -1.0), np.float32)
    mask = (1 << bits) - 1

    def payload(geom, lam_fn):  # no payload: no lambert term either
        return payload_of(geom, lam_fn()) if payload_of is not None else jnp.int32(0)

    o = jnp.asarray(pnt, jnp.float32)
    hdir, vslope = jnp.asarray(hdir, jnp.float32), jnp.asarray(vslope, jnp.float32)
    nh, nw = vslope.shape[0], hdir.shape[0]
    none = jnp.int32(_KEY_NONE)
    key = jnp.full((nh, nw), none)
    if spec.column_ids:
        idx, (tin, tout, nin, nout), (zlo, zhi) = _column_bounds(spec, model, data, o, hdir, vslope)
        gid = jnp.asarray(idx)
        p_in, p_out = (  # [G, W]
            payload(gid[:, None], lambda n=n: _side_lamberts(n, light)) for n in (nin, nout)
        )
        p_top, p_bot = (  # [G]
            payload(gid, lambda c=c: jnp.full(gid.shape, c, jnp.float32))
            for c in _cap_lamberts(light)
        )
        v = vslope[:, None]
        down, up = v < 0, v > 0
        for i in range(len(idx)):  # static unroll: one elementwise chain, one carried key
            ok, t_i, entry, side = _pixel_candidate(tin[i], tout[i], zlo[i], zhi[i])
            p_i = jnp.int32(0)
            if payload_of is not None:
                p_side = jnp.where(entry, p_in[i][None], p_out[i][None])
                p_cap = jnp.where(jnp.where(entry, down, up), p_top[i], p_bot[i])
                p_i = jnp.where(side, p_side, p_cap)
            key = jnp.minimum(key, jnp.where(ok, _pack(t_i, p_i, mask), none))
    if spec.row_planes:
        tr, gr, sr = _row_planes(spec, data, o, vslope)
        pr = payload(jnp.maximum(gr, 0), lambda: _lambert((sr,), light[2:]))
        kr = jnp.where(jnp.isfinite(tr) & (gr >= 0), _pack(tr, pr, mask), none)  # inf: masked
        key = jnp.minimum(key, kr[:, None])
    if spec.fallback:
        tf, gf, nf = _fallback_hits(spec, model, data, o, hdir, vslope)
        pf = payload(jnp.maximum(gf, 0), lambda: _lambert(tuple(nf[:, k] for k in range(3)), light))
        kf = jnp.where(jnp.isfinite(tf) & (gf >= 0), _pack(tf, pf, mask), none)
        key = jnp.minimum(key, kf.reshape(nh, nw))
    hit = key < jnp.int32(0x7F800000)
    dist = jax.lax.bitcast_convert_type(key & ~mask, jnp.float32)
    return jnp.where(hit, dist, NO_HIT), jnp.where(hit, key & mask, 0), hit


def cast_grid_coded(
    spec: CasterSpec,
    model: mjx.Model,
    data: mjx.Data,
    pnt: Array,
    hdir: Array,
    vslope: Array,
    light: Sequence[float],
) -> tuple[Array, Array, Array]:
    """:func:`cast_grid_lit` by one integer minimum: ``(dist, geom, lambert)`` [H, W].

    Every candidate hit becomes one int32 key (:func:`cast_grid_payload`'s distance bits) whose
    low bits hold a *face code*: which prism, and whether the ray enters or leaves it through a
    side or a cap; the floor and the per-pixel fallback hits get one code each. The prisms are
    reduced by a single running ``jnp.minimum`` (one carried value per pixel); the winner's
    exact distance, geom and lambert term are then read back from its code: one lookup in the
    per-column side tables or the per-row cap tables, so ``dist`` is exact (not rounded like
    :func:`cast_grid_payload`'s).

    The code's ``ceil(log2(4 G + 2))`` bits (``G`` column prisms) are taken from the
    comparison, so where two surfaces lie within a relative ``2**(bits - 23)`` in depth (about
    1e-5 for 16 prisms) the lower code wins (the floor first), which :func:`cast_grid`
    settles by exact distance; elsewhere the same hits as :func:`cast_grid` (tested).

    Args and returns: as :func:`cast_grid_lit`.
    """
    light = np.asarray(light, np.float32)
    o = jnp.asarray(pnt, jnp.float32)
    hdir, vslope = jnp.asarray(hdir, jnp.float32), jnp.asarray(vslope, jnp.float32)
    nh, nw = vslope.shape[0], hdir.shape[0]
    n_col = len(spec.column_ids)
    # codes: the floor 0 (it wins ties, as in cast_grid_lit), prism i entering through a side
    # 1 + i, leaving through a side 1 + G + i, entering / leaving through a cap 1 + 2G + i /
    # 1 + 3G + i, the fallback hits 1 + 4G
    c_row, c_fb = 0, 4 * n_col + 1
    mask = (1 << max(1, c_fb.bit_length())) - 1
    none = jnp.int32(_KEY_NONE)
    key = jnp.full((nh, nw), none)
    v = vslope[:, None]
    if n_col:
        idx, (tin, tout, nin, nout), (zlo, zhi) = _column_bounds(spec, model, data, o, hdir, vslope)
        for i in range(n_col):  # static unroll: one elementwise chain, one carried key
            ok, t_i, entry, side = _pixel_candidate(tin[i], tout[i], zlo[i], zhi[i])
            code = jnp.where(entry, 1 + i, 1 + n_col + i) + jnp.where(side, 0, 2 * n_col)
            key = jnp.minimum(key, jnp.where(ok, _pack(t_i, code, mask), none))
    if spec.row_planes:
        tr, gr, sr = _row_planes(spec, data, o, vslope)
        kr = jnp.where(jnp.isfinite(tr) & (gr >= 0), _pack(tr, jnp.int32(c_row), mask), none)
        key = jnp.minimum(key, kr[:, None])
    if spec.fallback:
        tf, gf, nf = _fallback_hits(spec, model, data, o, hdir, vslope)
        lf = _lambert(tuple(nf[:, k] for k in range(3)), light).reshape(nh, nw)
        tf, gf = tf.reshape(nh, nw), gf.reshape(nh, nw)
        kf = jnp.where(jnp.isfinite(tf) & (gf >= 0), _pack(tf, jnp.int32(c_fb), mask), none)
        key = jnp.minimum(key, kf)
    hit = key < jnp.int32(0x7F800000)
    code = (key & mask) - 1  # prisms: 0 .. 4G - 1
    t = jnp.full((nh, nw), NO_HIT)
    g = jnp.full((nh, nw), -1, jnp.int32)
    lam = jnp.zeros((nh, nw))
    if n_col:  # read the winner back: one lookup per pixel in the side or the cap tables
        wi, hi_ = jnp.arange(nw)[None, :], jnp.arange(nh)[:, None]
        lam_io = [_side_lamberts(n, light) for n in (nin, nout)]
        # materialised tables (a safeguard, in place in the measured GPU runs): a lookup fused
        # with the tables' producers could recompute them per pixel
        tab_t, tab_l, tab_z = jax.lax.optimization_barrier(
            (jnp.concatenate([tin, tout]), jnp.concatenate(lam_io), jnp.concatenate([zlo, zhi]))
        )  # [2G, W], [2G, W], [2G, H]
        side_k = jnp.clip(code, 0, 2 * n_col - 1)
        t_side, lam_side = tab_t[side_k, wi], tab_l[side_k, wi]
        t_cap = tab_z[jnp.clip(code - 2 * n_col, 0, 2 * n_col - 1), hi_]
        entering = (code < n_col) | ((code >= 2 * n_col) & (code < 3 * n_col))
        top = jnp.where(entering, v < 0, v > 0)
        lam_cap = jnp.where(top, *_cap_lamberts(light))
        is_side, is_col = code < 2 * n_col, (code >= 0) & (code < 4 * n_col)
        t = jnp.where(is_col, jnp.abs(jnp.where(is_side, t_side, t_cap)), t)
        g = jnp.where(is_col, jnp.asarray(idx)[jnp.clip(code, 0, 4 * n_col - 1) % n_col], g)
        lam = jnp.where(is_col, jnp.where(is_side, lam_side, lam_cap), lam)
    if spec.row_planes:
        on = code == c_row - 1
        t = jnp.where(on, tr[:, None], t)
        g = jnp.where(on, gr[:, None], g)
        lam = jnp.where(on, _lambert((sr,), light[2:])[:, None], lam)
    if spec.fallback:
        on = code == c_fb - 1
        t, g, lam = jnp.where(on, tf, t), jnp.where(on, gf, g), jnp.where(on, lf, lam)
    return jnp.where(hit, t, NO_HIT), jnp.where(hit, g, -1), jnp.where(hit, lam, 0.0)
