"""Target pixels found by colour, as the DQN report marked them (section 2.1.2.1).

The report converted the camera image to grey and set to 255 every pixel whose colour matched
the target's ("comparing the values to the colour of the target"), so anything of the target's
colour is marked: in its flat (B.2.4) the green obstacles were taken for the target. Here a
pixel is marked when its *rendered* (shaded) colour matches a target geom's material colour:

* its chromaticity ``rgb / (r + g + b)`` lies within ``target_chroma_tol`` of the reference's in
  every channel (the caster's shading scales a colour by ``ambient + diffuse * lambert``, which
  leaves the chromaticity unchanged unless a channel clips), and
* its brightest channel is at least ``target_min_value`` (dark pixels have no reliable hue).

The target geoms give only the reference colours (read from the traced model, so per-env
layouts with their own colours work). The mask from the target geoms' identity (which pixel
shows a target geom) is simulator state no camera has: it is kept as the PRIVILEGED camera
option ``target_mark="identity_privileged"`` (observation ``camera_lidar_idmask_privileged``).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

Array = jax.Array

TARGET_MARKS = ("colour", "identity_privileged")
"""How the camera finds target pixels: by colour (the report's) or by geom identity
(PRIVILEGED)."""


def chromaticity(rgb: Array) -> Array:
    """``rgb / (r + g + b)`` over the last axis (0 for black)."""
    s = jnp.sum(rgb, axis=-1, keepdims=True)
    return rgb / jnp.maximum(s, 1e-6)


def reference_chroma(base: Array, target_geoms) -> Array:
    """Chromaticity of every target geom's unshaded colour, ``[T, 3]`` (``base`` [ngeom, 3])."""
    return chromaticity(base[jnp.asarray(tuple(target_geoms), jnp.int32)])


def colour_match(rgb: Array, refs: Array, tol: float, min_value: float) -> Array:
    """Pixels ``rgb [..., 3]`` (shaded, in [0, 1]) that match one of the reference
    chromaticities ``refs [T, 3]`` within ``tol`` per channel and have a channel of at least
    ``min_value``; bool ``[...]``."""
    c = chromaticity(rgb)
    d = jnp.max(jnp.abs(c[..., None, :] - refs), axis=-1)  # [..., T]
    return jnp.any(d <= tol, axis=-1) & (jnp.max(rgb, axis=-1) >= min_value)
