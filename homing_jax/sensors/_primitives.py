"""Ray-primitive intersections of the exact caster, with the semantics of ``mujoco.mj_ray``.

Internal to :mod:`homing_jax.sensors`: :mod:`~homing_jax.sensors.raycast` builds the public
exact caster on these tests and the 2.5-D grid backend (:mod:`~homing_jax.sensors._grid`) casts
the geoms it cannot take per pixel with them. Points and vectors are tuples of three arrays
``[R, G]`` in the geom's local frame: solving there keeps float32 exact enough (no large world
coordinates cancel). A hit is a ``(t, geom, normal)`` triple of ``[R]``, ``[R]``, ``[R, 3]``
arrays; no hit is ``t = inf``, ``geom = -1``.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

Array = jax.Array
MINVAL = 1e-15  # mjMINVAL: below this a direction component counts as zero, as in mj_ray
INF = jnp.inf


def _to_local(o: Array, v: Array, pos: Array, mat: Array):
    """World rays ``o, v`` [R, 3] into the frames of geoms ``pos`` [G, 3], ``mat`` [G, 3, 3]."""
    dif = [o[:, None, j] - pos[None, :, j] for j in range(3)]  # subtract first: no cancellation
    vec = [v[:, None, j] for j in range(3)]
    lp = tuple(sum(dif[j] * mat[None, :, j, k] for j in range(3)) for k in range(3))
    lv = tuple(sum(vec[j] * mat[None, :, j, k] for j in range(3)) for k in range(3))
    return lp, lv


def roots(p, v, r2):
    """Roots of ``|p + t v|^2 = r2`` (any number of components), stable in float32.

    The closest approach ``t0`` is found first; the discriminant then only involves the small
    perpendicular offset, not the difference of two large squares.
    """
    a = sum(vi * vi for vi in v)
    ok_a = a > MINVAL
    a_s = jnp.where(ok_a, a, 1.0)
    t0 = -sum(pi * vi for pi, vi in zip(p, v, strict=True)) / a_s
    q = sum((pi + t0 * vi) ** 2 for pi, vi in zip(p, v, strict=True))
    disc = (r2 - q) / a_s
    ok = ok_a & (disc >= 0.0)
    s = jnp.sqrt(jnp.where(ok, disc, 0.0))
    return t0 - s, t0 + s, ok


def _first(t1, t2, ok):
    """Smallest non-negative of two roots, inf when neither is."""
    return jnp.where(ok & (t1 >= 0), t1, jnp.where(ok & (t2 >= 0), t2, INF))


def slab(p, v, s):
    """Interval of ``t`` with ``|p + t v| <= s``; empty is ``(inf, -inf)``. Never NaN."""
    par = jnp.abs(v) <= MINVAL
    inv = 1.0 / jnp.where(par, 1.0, v)
    t1, t2 = (-s - p) * inv, (s - p) * inv
    inside = jnp.abs(p) <= s
    lo = jnp.where(par, jnp.where(inside, -INF, INF), jnp.minimum(t1, t2))
    hi = jnp.where(par, jnp.where(inside, INF, -INF), jnp.maximum(t1, t2))
    return lo, hi


def _t_plane(lp, lv, s):
    down = lv[2] < -MINVAL  # front face only
    t = -lp[2] / jnp.where(down, lv[2], -1.0)
    x, y = lp[0] + t * lv[0], lp[1] + t * lv[1]
    inside = ((s[0] <= 0) | (jnp.abs(x) <= s[0])) & ((s[1] <= 0) | (jnp.abs(y) <= s[1]))
    return jnp.where(down & (t >= 0) & inside, t, INF)


def _t_sphere(lp, lv, s):
    return _first(*roots(lp, lv, s[0] * s[0]))


def _t_ellipsoid(lp, lv, s):
    p = tuple(pi / si for pi, si in zip(lp, s, strict=True))
    v = tuple(vi / si for vi, si in zip(lv, s, strict=True))
    return _first(*roots(p, v, 1.0))


def _t_box(lp, lv, s):
    ivs = [slab(lp[k], lv[k], s[k]) for k in range(3)]
    lo = jnp.maximum(jnp.maximum(ivs[0][0], ivs[1][0]), ivs[2][0])
    hi = jnp.minimum(jnp.minimum(ivs[0][1], ivs[1][1]), ivs[2][1])
    return jnp.where((lo <= hi) & (hi >= 0), jnp.where(lo >= 0, lo, hi), INF)


def _t_side(lp, lv, r, h):
    """Round side of a z-axis cylinder: first non-negative root, kept if within height."""
    t = _first(*roots(lp[:2], lv[:2], r * r))
    z = lp[2] + jnp.where(jnp.isfinite(t), t, 0.0) * lv[2]
    return jnp.where(jnp.abs(z) <= h, t, INF)


def _t_cylinder(lp, lv, s):
    r, h = s[0], s[1]
    best = _t_side(lp, lv, r, h)
    nz = jnp.abs(lv[2]) > MINVAL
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
        t1, t2, ok = roots(p, lv, r * r)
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


def merge(best, cand):
    """Keep the nearer of two (t, geom, normal) hits; equal distances go to the lower id."""
    t0, g0, n0 = best
    t1, g1, n1 = cand
    better = (t1 < t0) | ((t1 == t0) & (g1 >= 0) & ((g0 < 0) | (g1 < g0)))
    return (
        jnp.where(better, t1, t0),
        jnp.where(better, g1, g0),
        jnp.where(better[:, None], n1, n0),
    )


def cast_groups(groups, model, data, o, v):
    """Nearest hit of rays ``o, v`` [R, 3] among ``(kind, geom ids)`` groups: (t, geom, normal)."""
    r = o.shape[0]
    best = (jnp.full((r,), INF), jnp.full((r,), -1, jnp.int32), jnp.zeros((r, 3)))
    for kind, ids in groups:
        best = merge(best, _cast_group(kind, ids, model, data, o, v))
    return best
