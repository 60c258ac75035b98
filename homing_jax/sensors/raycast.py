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

Two casters share the primitive tests (:mod:`~homing_jax.sensors._primitives`).
:func:`cast_rays` (here) is exact for arbitrary rays: every ray is tested against every selected
geom as dense ``[rays, geoms]`` array math per geom type, then min-reduced. The cameras and
lidars of :mod:`homing_jax.sensors` pick the fast 2.5-D backend of a *level* sensor themselves
(:mod:`~homing_jax.sensors._grid`: upright prisms cast once per column and row, the floor once
per row, the rest per pixel with the same tests); both give the same hits up to float rounding
(tested).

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

from homing_jax.sensors._primitives import cast_groups

Array = jax.Array
NO_HIT = -1.0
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
            is a speed knob of the grid backend's Hits caster
            (:func:`~homing_jax.sensors._grid.cast_grid`: lidars, depth/normal consumers).
            Shading cameras use their own reductions (:mod:`~homing_jax.sensors._grid_shading`).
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


def _finish(t, g, n, shape) -> Hits:
    """:class:`Hits` of shape ``shape`` from flat ``(t, geom, normal)``; no hit as ``NO_HIT``."""
    hit = jnp.isfinite(t) & (g >= 0)
    return Hits(
        dist=jnp.where(hit, t, NO_HIT).reshape(shape),
        geom=jnp.where(hit, g, -1).astype(jnp.int32).reshape(shape),
        normal=jnp.where(hit[:, None], n, 0.0).reshape((*shape, 3)),
    )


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
    return _finish(*cast_groups(spec.groups, model, data, o, v), shape)
