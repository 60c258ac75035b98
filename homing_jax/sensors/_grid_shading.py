"""Shading casters of the 2.5-D grid backend: the nearest hit as (distance, payload), no normal.

Internal to :mod:`homing_jax.sensors` (the camera and the lidar pick one per backend, see
:func:`~homing_jax.sensors.camera.shading_caster`). All build on the per-column and per-row
bounds of :mod:`~homing_jax.sensors._grid` and give its hits (tested):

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

from homing_jax.sensors._grid import (
    cast_row_planes,
    column_bounds,
    fallback_hits,
    pixel_candidate,
    row_planes,
)
from homing_jax.sensors._primitives import INF
from homing_jax.sensors.raycast import NO_HIT, CasterSpec

Array = jax.Array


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
    t = jnp.full((nh, nw), INF)
    g = jnp.full((nh, nw), -1, jnp.int32)
    lam = jnp.zeros((nh, nw))
    if spec.column_ids:
        idx, (tin, tout, nin, nout), (zlo, zhi) = column_bounds(spec, model, data, o, hdir, vslope)
        lam_in, lam_out = (_side_lamberts(n, light) for n in (nin, nout))
        lam_top, lam_bot = _cap_lamberts(light)
        v = vslope[:, None]
        down, up = v < 0, v > 0
        for i in range(len(idx)):  # static unroll: one elementwise chain
            ok, t_i, entry, side = pixel_candidate(tin[i], tout[i], zlo[i], zhi[i])
            t_i = jnp.where(ok, t_i, INF)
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
        tr, gr, nr = cast_row_planes(spec, data, o, vslope, nw)
        best = _merge_lit(best, (tr, gr, _lambert((nr[:, 2],), light[2:])))
    if spec.fallback:
        tf, gf, nf = fallback_hits(spec, model, data, o, hdir, vslope)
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
    """``_grid.merge`` for (t, geom, scalar) triples."""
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
        idx, (tin, tout, nin, nout), (zlo, zhi) = column_bounds(spec, model, data, o, hdir, vslope)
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
            ok, t_i, entry, side = pixel_candidate(tin[i], tout[i], zlo[i], zhi[i])
            p_i = jnp.int32(0)
            if payload_of is not None:
                p_side = jnp.where(entry, p_in[i][None], p_out[i][None])
                p_cap = jnp.where(jnp.where(entry, down, up), p_top[i], p_bot[i])
                p_i = jnp.where(side, p_side, p_cap)
            key = jnp.minimum(key, jnp.where(ok, _pack(t_i, p_i, mask), none))
    if spec.row_planes:
        tr, gr, sr = row_planes(spec, data, o, vslope)
        pr = payload(jnp.maximum(gr, 0), lambda: _lambert((sr,), light[2:]))
        kr = jnp.where(jnp.isfinite(tr) & (gr >= 0), _pack(tr, pr, mask), none)  # inf: masked
        key = jnp.minimum(key, kr[:, None])
    if spec.fallback:
        tf, gf, nf = fallback_hits(spec, model, data, o, hdir, vslope)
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
        idx, (tin, tout, nin, nout), (zlo, zhi) = column_bounds(spec, model, data, o, hdir, vslope)
        for i in range(n_col):  # static unroll: one elementwise chain, one carried key
            ok, t_i, entry, side = pixel_candidate(tin[i], tout[i], zlo[i], zhi[i])
            code = jnp.where(entry, 1 + i, 1 + n_col + i) + jnp.where(side, 0, 2 * n_col)
            key = jnp.minimum(key, jnp.where(ok, _pack(t_i, code, mask), none))
    if spec.row_planes:
        tr, gr, sr = row_planes(spec, data, o, vslope)
        kr = jnp.where(jnp.isfinite(tr) & (gr >= 0), _pack(tr, jnp.int32(c_row), mask), none)
        key = jnp.minimum(key, kr[:, None])
    if spec.fallback:
        tf, gf, nf = fallback_hits(spec, model, data, o, hdir, vslope)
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
