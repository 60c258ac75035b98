"""Pinhole camera by ray casting: depth, colour, segmentation, grey and target mask.

The camera sits at the robot's ``camera`` site looking along the site's +x axis (y left, z up).
Pixel ``(r, c)`` (row 0 at the top, column 0 at the left) looks along
``forward + u_c * left + v_r * up`` with ``u_c = (W/2 - c - 0.5) / f``, ``v_r = (H/2 - r - 0.5)
/ f_v`` with ``f = (W/2) / tan(hfov/2)`` and ``f_v = f`` (square pixels, so the vertical fov
follows from H/W) or, with ``vfov_deg``, ``f_v = (H/2) / tan(vfov/2)`` (a sensor of another
aspect ratio resized to W x H, as the DQN report's 640x480 Pi camera resized to 84x84).

* ``depth`` is the *z-depth* (distance along the optical axis, as a depth camera or MuJoCo's
  renderer reports) by default, or the along-ray range with ``depth="ray"``; pixels with no hit
  or beyond ``far_m`` read ``far_m`` (the far plane clips geometry, GL-style); hits nearer than
  ``near_m`` read ``near_m`` (a robot touching a wall still sees the wall).
* ``rgb`` in [0, 1]: the geom's material colour (its own rgba without material) times
  ``ambient + diffuse * max(0, -n . light)`` for a fixed directional light; sky colour where no
  geom is hit; the floor may be given its own colour.
* ``seg`` is the geom id, -1 for sky; ``grey`` is the ITU-R 601 luma of ``rgb``; ``target``
  marks the pixels whose shaded colour matches a target geom's colour
  (:mod:`~homing_jax.sensors.target_colour`: the report's marking, so green distractors are
  marked too), or, with the PRIVILEGED ``target_mark="identity_privileged"``, the pixels that
  show a target geom.

``level=True`` (default) models the camera as level: its frame is the site position and the
heading of the site's x axis, ignoring the small roll and pitch a flat robot picks up in the
physics. That makes every column a vertical plane, which the fast 2.5-D caster
(:mod:`~homing_jax.sensors._grid`, internal) exploits; ``fast=False`` casts every pixel
exactly instead (same image up to float rounding), and ``level=False`` uses the full site
orientation (always per pixel). The robot's own geoms are never seen.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct
from mujoco import mjx

from homing_jax.sensors._grid import cast_grid
from homing_jax.sensors._grid_shading import cast_grid_coded, cast_grid_lit, cast_grid_payload
from homing_jax.sensors.camera_static import CameraStatic
from homing_jax.sensors.raycast import CasterSpec, Hits, cast_rays, make_caster_spec
from homing_jax.sensors.target_colour import (
    chromaticity,
    colour_match,
    reference_chroma,
)
from homing_jax.sim.scene import Scene

Array = jax.Array
LUMA = (0.299, 0.587, 0.114)


@dataclasses.dataclass(frozen=True)
class Camera:
    """A camera bound to a scene: static config plus static ids (hashable).

    Attributes:
        static: the :class:`CameraStatic`.
        spec: geoms the camera sees (the robot excluded).
        site: site id of the camera.
        floor_geom: geom id of the floor (for ``floor_rgb``).
        target_geoms: the target's geom ids: their colours are the references of the colour
            mask (their identity makes only the PRIVILEGED identity mask).
    """

    static: CameraStatic
    spec: CasterSpec
    site: int
    floor_geom: int
    target_geoms: tuple[int, ...]


@struct.dataclass
class CameraImage:
    """One rendered frame; all [H, W] (rgb [H, W, 3]).

    Attributes:
        depth: metres (see module docstring), float32.
        rgb: float32 in [0, 1].
        seg: geom id, -1 for sky, int32.
        grey: float32 in [0, 1].
        target: bool, the pixel is marked as target (by colour, or PRIVILEGED by identity).
    """

    depth: Array
    rgb: Array
    seg: Array
    grey: Array
    target: Array


def make_camera(
    scene: Scene,
    static: CameraStatic | None = None,
    group_mask: Sequence[bool] | None = None,
    column_reduce: str = "auto",
) -> Camera:
    """Bind a camera to a scene's robot (host side, once).

    Args:
        scene: the loaded scene.
        static: camera config (default :class:`CameraStatic`).
        group_mask: geom groups 0..5 the camera sees (``None``: all).
        column_reduce: reduction of the column caster (see ``CasterSpec``).
    """
    info = scene.info
    spec = make_caster_spec(
        scene.mj_model, info.robot_geoms, group_mask, column_reduce=column_reduce
    )
    return Camera(
        static=static or CameraStatic(),
        spec=spec,
        site=info.camera_site,
        floor_geom=info.floor_geom,
        target_geoms=tuple(info.target_geoms),
    )


def pixel_slopes(static: CameraStatic) -> tuple[np.ndarray, np.ndarray]:
    """``(u [W], v [H])``: left and up offsets of the pixel rays per unit of forward distance."""
    f, fv = static.focal_px, static.focal_v_px
    u = (0.5 * static.width - np.arange(static.width) - 0.5) / f
    v = (0.5 * static.height - np.arange(static.height) - 0.5) / fv
    return u.astype(np.float32), v.astype(np.float32)


def sensor_frame(data: mjx.Data, site: int, level: bool) -> tuple[Array, Array, Array, Array]:
    """``(origin, forward, left, up)`` of a site; a level frame keeps only the heading."""
    o, mat = data.site_xpos[site], data.site_xmat[site]
    if not level:
        return o, mat[:, 0], mat[:, 1], mat[:, 2]
    hx, hy = mat[0, 0], mat[1, 0]
    norm = jnp.sqrt(hx * hx + hy * hy)
    c, s = jnp.where(norm > 1e-9, hx / norm, 1.0), jnp.where(norm > 1e-9, hy / norm, 0.0)
    zero, one = jnp.zeros_like(c), jnp.ones_like(c)
    return o, jnp.stack([c, s, zero]), jnp.stack([-s, c, zero]), jnp.stack([zero, zero, one])


def _level_grid(cam: Camera, data: mjx.Data) -> tuple[Array, Array, np.ndarray]:
    """``(origin [3], hdir [W, 2], vslope [H])`` of the level camera's ray grid."""
    u, v = pixel_slopes(cam.static)
    o, fwd, left, _ = sensor_frame(data, cam.site, True)
    return o, fwd[None, :2] + u[:, None] * left[None, :2], v


def cast_camera(cam: Camera, model: mjx.Model, data: mjx.Data) -> Hits:
    """Raw hits of every pixel, [H, W]; ``dist`` is the z-depth (unit forward component)."""
    st = cam.static
    if st.fast:
        return cast_grid(cam.spec, model, data, *_level_grid(cam, data))
    u, v = pixel_slopes(st)
    o, fwd, left, up = sensor_frame(data, cam.site, st.level)
    dirs = fwd + u[None, :, None] * left + v[:, None, None] * up  # [H, W, 3]
    return cast_rays(cam.spec, model, data, o, dirs)


def geom_rgb(model: mjx.Model) -> Array:
    """Colour of every geom, [ngeom, 3]: its material's rgba if it has one, else its own."""
    rgb = model.geom_rgba[:, :3]
    if model.mat_rgba.shape[0] == 0:
        return rgb
    matid = jnp.asarray(model.geom_matid)
    mat_rgb = model.mat_rgba[jnp.maximum(matid, 0), :3]
    return jnp.where((matid >= 0)[:, None], mat_rgb, rgb)


def _light(st: CameraStatic) -> np.ndarray:
    light = np.asarray(st.light_dir, np.float32)
    return light / np.linalg.norm(light)


def _base_rgb(cam: Camera, model: mjx.Model) -> Array:
    """Unshaded colour of every geom as this camera sees it, [ngeom, 3]."""
    base = geom_rgb(model)
    if cam.static.floor_rgb is not None:
        base = base.at[cam.floor_geom].set(jnp.asarray(cam.static.floor_rgb, jnp.float32))
    return base


def _shade(cam: Camera, model: mjx.Model, seg: Array, lam: Array, hit: Array):
    """``(rgb [H, W, 3], grey [H, W])`` of the shaded image; ``lam`` = max(0, -n . light)."""
    st = cam.static
    base = _base_rgb(cam, model)
    shade = st.ambient + st.diffuse * lam
    idx = jnp.maximum(seg, 0)
    col = base[idx] * shade[..., None]
    sky = jnp.asarray(st.sky_rgb, jnp.float32)
    rgb = jnp.where(hit[..., None], jnp.clip(col, 0.0, 1.0), sky)
    return rgb, jnp.where(hit, _grey_of(st, base, idx, lam), jnp.float32(_sky_luma(st)))


def _sky_luma(st: CameraStatic) -> float:
    """Grey of the sky colour, in [0, 1]."""
    return min(1.0, max(0.0, sum(st.sky_rgb[i] * LUMA[i] for i in range(3))))


def render(cam: Camera, model: mjx.Model, data: mjx.Data) -> CameraImage:
    """Render one robot's camera (vmap over envs).

    Args:
        cam: the bound camera.
        model: MJX model (sizes, colours).
        data: MJX data after kinematics (geom and site poses).

    Returns:
        The :class:`CameraImage`. The fast level camera's caster is
        :func:`shading_caster`'s.
    """
    return _render(cam, model, data, shading_caster())


def shading_caster():
    """The fast level camera's shading caster for the default backend (internal choice).

    ``cast_grid_coded`` of :mod:`~homing_jax.sensors._grid_shading` (one integer minimum, then
    one table lookup per pixel) on accelerators; its ``cast_grid_lit`` (a running minimum
    carrying three values, no lookup) on XLA:CPU, whose generic gather makes
    the coded read-back several times slower there (``benchmarks/render.py --ab``). Both give
    the same images (tested).
    """
    return cast_grid_lit if jax.default_backend() == "cpu" else cast_grid_coded


def _render(cam: Camera, model: mjx.Model, data: mjx.Data, caster) -> CameraImage:
    """:func:`render` with the fast path's shading caster given (``cast_grid_coded``, or
    ``cast_grid_lit``, the previous one, which the render benchmark times beside it)."""
    st = cam.static
    if st.fast:  # shading terms straight from the column caster: no per-pixel normals
        z, geom, lam = caster(cam.spec, model, data, *_level_grid(cam, data), _light(st))
    else:
        h = cast_camera(cam, model, data)
        z, geom = h.dist, h.geom
        light = _light(st)
        lam = jnp.maximum(0.0, -sum(h.normal[..., i] * float(light[i]) for i in range(3)))
    z = _depth_along(st, z)
    hit = (geom >= 0) & (z <= st.far_m)  # the far plane clips
    depth = jnp.where(hit, jnp.clip(z, st.near_m, st.far_m), st.far_m)
    seg = jnp.where(hit, geom, -1)
    rgb, grey = _shade(cam, model, seg, lam, hit)
    if st.target_mark == "colour":
        target = jnp.where(hit, _matches(cam, model, rgb), _sky_marked(cam, model))
    else:  # PRIVILEGED: which geom the pixel shows
        target = _is_target_geom(cam, seg)
    return CameraImage(depth=depth, rgb=rgb, seg=seg, grey=grey, target=target)


def _is_target_geom(cam: Camera, geom: Array) -> Array:
    """PRIVILEGED identity mask: ``geom`` is one of the target's geoms."""
    out = jnp.zeros(jnp.shape(geom), bool)
    for g in cam.target_geoms:
        out = out | (geom == int(g))
    return out


def _matches(cam: Camera, model: mjx.Model, rgb: Array) -> Array:
    """Colour mask of shaded colours ``rgb [..., 3]`` against the target's colour: the
    configured ``target_rgb``, or the target geoms' own colours where it is ``None``."""
    st = cam.static
    if st.target_rgb is not None:
        refs = chromaticity(jnp.asarray([st.target_rgb], jnp.float32))
    else:
        refs = reference_chroma(_base_rgb(cam, model), cam.target_geoms)
    return colour_match(rgb, refs, st.target_chroma_tol, st.target_min_value)


def _sky_marked(cam: Camera, model: mjx.Model) -> Array:
    """Whether the sky colour itself matches the target's (a scalar; False in every scene)."""
    return _matches(cam, model, jnp.asarray(cam.static.sky_rgb, jnp.float32))


def _depth_along(st: CameraStatic, z: Array) -> Array:
    """Z-depth [H, W] as the camera reports it: unchanged, or along the ray (``depth="ray"``)."""
    if st.depth != "ray":
        return z
    u, v = pixel_slopes(st)
    return z * np.sqrt(1.0 + u[None, :] ** 2 + v[:, None] ** 2)


def encode_grey(grey: Array, target: Array, mark_target: bool = True) -> Array:
    """Grey [H, W] in [0, 1] as uint8: ``round(254 g)`` with target pixels 255 (``mark_target``,
    the DQN report's encoding), else ``round(255 g)``."""
    g = jnp.clip(grey, 0.0, 1.0)
    if mark_target:
        return jnp.where(target, 255.0, jnp.round(254.0 * g)).astype(jnp.uint8)
    return jnp.round(255.0 * g).astype(jnp.uint8)


def _grey_of(st: CameraStatic, base: Array, geom: Array, lam: Array) -> Array:
    """Grey in [0, 1] of geoms ``geom`` lit by ``lam``: the luma of the shaded rgb."""
    shade = st.ambient + st.diffuse * lam
    if st.ambient + st.diffuse > 1.0:  # colours may clip: grey from the clipped rgb
        rgb = jnp.clip(base[geom] * shade[..., None], 0.0, 1.0)
        return sum(rgb[..., i] * LUMA[i] for i in range(3))
    # no clipping, so luma(base * shade) = luma(base) * shade: one table lookup, not three
    luma = sum(base[:, i] * LUMA[i] for i in range(3))
    return luma[geom] * shade


def render_grey_u8(
    cam: Camera, model: mjx.Model, data: mjx.Data, mark_target: bool = True
) -> tuple[Array, Array]:
    """The grey image as uint8 and the target mask, [H, W] each (vmap over envs).

    The bytes of :func:`encode_grey` of :func:`render`'s grey image. With the fast
    level camera the grey byte and the target flag of every candidate hit are resolved per
    image column and per geom, then packed under its distance and reduced by one integer
    minimum (``cast_grid_payload`` of :mod:`~homing_jax.sensors._grid_shading`): one fused pass
    per pixel and no per-pixel colour lookup. Equal to encoding :func:`render`'s image except
    where two surfaces lie within a relative 6e-5 of each other in depth (tested).
    """
    st = cam.static
    scale = 254.0 if mark_target else 255.0
    if not st.fast:
        img = render(cam, model, data)
        return encode_grey(img.grey, img.target, mark_target), img.target
    base = _base_rgb(cam, model)

    def payload_of(geom, lam):
        geom = jnp.asarray(geom, jnp.int32)
        val = jnp.round(scale * jnp.clip(_grey_of(st, base, geom, lam), 0.0, 1.0))
        if st.target_mark == "colour":  # the shaded colour, as render() shades it
            shade = st.ambient + st.diffuse * lam
            rgb = jnp.clip(base[jnp.maximum(geom, 0)] * shade[..., None], 0.0, 1.0)
            is_t = _matches(cam, model, rgb)
        else:  # PRIVILEGED identity
            is_t = _is_target_geom(cam, geom)
        if mark_target:
            val = jnp.where(is_t, 255.0, val)
        return val.astype(jnp.int32) | (is_t.astype(jnp.int32) << 8)

    z, payload, hit = cast_grid_payload(
        cam.spec, model, data, *_level_grid(cam, data), _light(st), payload_of, bits=9
    )
    hit = hit & (_depth_along(st, z) <= st.far_m)  # the far plane clips
    sky_t = _sky_marked(cam, model) if st.target_mark == "colour" else jnp.bool_(False)
    sky = round(scale * _sky_luma(st))
    sky = jnp.where(sky_t & mark_target, 255, sky)
    grey = jnp.where(hit, payload & 0xFF, sky).astype(jnp.uint8)
    return grey, jnp.where(hit, (payload >> 8) == 1, sky_t)
