"""The DSOM paper's "retina": per vertical image stripe, the ratio of pixels of a given hue.

A stripe is a band of image columns; its value is the fraction of its pixels whose HSV hue lies
in ``hue_deg`` (and that are saturated and bright enough for the hue to mean anything), so each
value is in [0, 1]. The paper's default is three blue stripes at the left, middle and right of
the image (abscissas 80, 160, 240 of 320, i.e. fractions 0.25, 0.5, 0.75).

Stripe positions and widths are in one of three units: ``"fraction"`` of the image width,
``"column"`` (pixel columns; a position is the stripe centre, column ``c`` spans ``[c, c+1)``),
or ``"deg"`` (angle from the optical axis, positive to the left, as the paper's -16/0/+16 deg;
needs the camera's ``hfov_deg``). A column belongs to a stripe when its centre lies inside it; a
stripe narrower than a column takes the nearest column.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np

Array = jax.Array


@dataclasses.dataclass(frozen=True)
class RetinaStatic:
    """Static retina config.

    Attributes:
        positions: stripe centres, in ``units``.
        width: stripe width, in ``units``.
        units: ``"fraction"``, ``"column"`` or ``"deg"``.
        hfov_deg: the camera's horizontal fov (used by ``"deg"`` only).
        hue_deg: ``(lo, hi)`` hue band in degrees; ``lo > hi`` wraps through 0 (e.g. red
            ``(340, 20)``). Default blue.
        min_saturation / min_value: pixels below either have no reliable hue and never count.
    """

    positions: tuple[float, ...] = (0.25, 0.5, 0.75)
    width: float = 1.0 / 16.0
    units: str = "fraction"
    hfov_deg: float = 62.2
    hue_deg: tuple[float, float] = (200.0, 260.0)
    min_saturation: float = 0.35
    min_value: float = 0.08

    def __post_init__(self):
        if self.units not in ("fraction", "column", "deg"):
            raise ValueError(f"units must be 'fraction', 'column' or 'deg', got {self.units!r}")
        if not self.positions:
            raise ValueError("a retina needs at least one stripe")
        if self.width <= 0:
            raise ValueError(f"stripe width must be positive, got {self.width}")


def _column_of(x: float, static: RetinaStatic, w: int) -> float:
    """Horizontal image coordinate (0 = left edge, w = right edge) of a position in ``units``."""
    if static.units == "fraction":
        return x * w
    if static.units == "column":
        return x + 0.5  # centre of column x
    f = 0.5 * w / math.tan(math.radians(0.5 * static.hfov_deg))
    return 0.5 * w - f * math.tan(math.radians(x))


def stripe_weights(static: RetinaStatic, width_px: int) -> np.ndarray:
    """Static column-membership matrix [n_stripes, W] (each row sums to 1)."""
    centres = np.arange(width_px) + 0.5
    rows = []
    for p in static.positions:
        a = _column_of(p - 0.5 * static.width, static, width_px)
        b = _column_of(p + 0.5 * static.width, static, width_px)
        lo, hi = min(a, b), max(a, b)
        m = (centres >= lo) & (centres < hi)
        if not m.any():
            m[int(np.clip(np.floor(0.5 * (lo + hi)), 0, width_px - 1))] = True
        rows.append(m / m.sum())
    return np.stack(rows).astype(np.float32)


def rgb_to_hsv(rgb: Array) -> tuple[Array, Array, Array]:
    """Hue (deg, [0, 360)), saturation and value of an RGB image in [0, 1] (``[..., 3]``)."""
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    mx = jnp.maximum(jnp.maximum(r, g), b)
    mn = jnp.minimum(jnp.minimum(r, g), b)
    delta = mx - mn
    d = jnp.where(delta > 0, delta, 1.0)
    h = jnp.where(
        mx == r, jnp.mod((g - b) / d, 6.0), jnp.where(mx == g, (b - r) / d + 2.0, (r - g) / d + 4.0)
    )
    h = jnp.where(delta > 0, 60.0 * h, 0.0)
    s = jnp.where(mx > 0, delta / jnp.where(mx > 0, mx, 1.0), 0.0)
    return h, s, mx


def hue_mask(rgb: Array, static: RetinaStatic) -> Array:
    """Pixels whose hue is in the band (bool, the image's [H, W])."""
    h, s, v = rgb_to_hsv(rgb)
    lo, hi = static.hue_deg
    band = (h >= lo) & (h <= hi) if lo <= hi else (h >= lo) | (h <= hi)
    return band & (s >= static.min_saturation) & (v >= static.min_value)


def retina(rgb: Array, static: RetinaStatic) -> Array:
    """Hue ratio of each stripe of one RGB image [H, W, 3] -> float32 [n_stripes] in [0, 1]."""
    frac_per_column = jnp.mean(hue_mask(rgb, static).astype(jnp.float32), axis=0)  # [W]
    w = jnp.asarray(stripe_weights(static, rgb.shape[-2]))
    return jnp.sum(w * frac_per_column[None, :], axis=1)
