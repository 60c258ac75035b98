"""Static config of the ray-cast pinhole camera (:mod:`homing_jax.sensors.camera`)."""

from __future__ import annotations

import dataclasses
import math

from homing_jax.sensors.target_colour import TARGET_MARKS


@dataclasses.dataclass(frozen=True)
class CameraStatic:
    """Static camera config (changes shapes or the program).

    Attributes:
        width / height: image size in pixels.
        hfov_deg: horizontal field of view (62.2 deg: TurtleBot3 waffle_pi's Raspberry Pi
            camera v2).
        vfov_deg: vertical field of view; ``None``: square pixels (``2 atan(H/W tan(hfov/2))``,
            62.2 deg at 84x84). The Pi camera v2's 4:3 sensor (640x480) has 48.8 deg, which a
            resize to 84x84 keeps.
        near_m / far_m: depth clamp and far clipping plane (see module docstring).
        depth: ``"z"`` (optical-axis distance) or ``"ray"`` (along-ray distance).
        level: level camera (heading only, see module docstring).
        fast: use the 2.5-D column caster (needs ``level``).
        light_dir: direction the light travels (world), normalised internally; the default is
            the scenes' ``sun``.
        ambient / diffuse: shading weights.
        sky_rgb: colour where nothing is hit.
        floor_rgb: colour of the floor geom; ``None`` keeps its material colour.
        target_mark: ``"colour"`` (the report's: pixels of the target's colour) or
            ``"identity_privileged"`` (PRIVILEGED: pixels showing a target geom).
        target_rgb: the colour the ``"colour"`` mark compares with, as the report compared with
            "the colour of the target" it knew. ``None`` reads the target geoms' own material
            colours at every render instead, so the mark follows the target geom when it is
            recoloured (the camera then knows which geom is the target).
        target_chroma_tol / target_min_value: the colour match's chromaticity tolerance per
            channel and minimum brightest channel (see :mod:`~homing_jax.sensors.target_colour`).
    """

    width: int = 84
    height: int = 84
    hfov_deg: float = 62.2
    vfov_deg: float | None = None
    near_m: float = 0.01
    far_m: float = 20.0
    depth: str = "z"
    level: bool = True
    fast: bool = True
    light_dir: tuple[float, float, float] = (0.3, 0.2, -1.0)
    ambient: float = 0.4
    diffuse: float = 0.6
    sky_rgb: tuple[float, float, float] = (0.62, 0.76, 0.92)
    floor_rgb: tuple[float, float, float] | None = None
    target_mark: str = "colour"
    target_rgb: tuple[float, float, float] | None = None
    target_chroma_tol: float = 0.1
    target_min_value: float = 0.2

    def __post_init__(self):
        if self.width < 1 or self.height < 1:
            raise ValueError(f"camera size must be positive, got {self.width}x{self.height}")
        if not 0.0 < self.hfov_deg < 180.0:
            raise ValueError(f"hfov_deg must be in (0, 180), got {self.hfov_deg}")
        if self.vfov_deg is not None and not 0.0 < self.vfov_deg < 180.0:
            raise ValueError(f"vfov_deg must be None or in (0, 180), got {self.vfov_deg}")
        if self.target_rgb is not None:
            rgb = tuple(float(c) for c in self.target_rgb)
            if len(rgb) != 3 or not all(0.0 <= c <= 1.0 for c in rgb) or max(rgb) <= 0.0:
                raise ValueError(
                    f"target_rgb must be None or 3 values in [0, 1], not all 0; got "
                    f"{self.target_rgb!r}"
                )
            object.__setattr__(self, "target_rgb", rgb)
        if not 0.0 <= self.near_m < self.far_m:
            raise ValueError(f"need 0 <= near_m < far_m, got {self.near_m}, {self.far_m}")
        if self.depth not in ("z", "ray"):
            raise ValueError(f"depth must be 'z' or 'ray', got {self.depth!r}")
        if self.fast and not self.level:
            raise ValueError("fast=True (column caster) needs level=True")
        if self.target_mark not in TARGET_MARKS:
            raise ValueError(f"target_mark must be one of {TARGET_MARKS}, got {self.target_mark!r}")
        if not (0.0 <= self.target_chroma_tol <= 1.0 and 0.0 <= self.target_min_value <= 1.0):
            raise ValueError("target_chroma_tol and target_min_value must lie in [0, 1]")

    @property
    def focal_px(self) -> float:
        """Focal length in pixels."""
        return 0.5 * self.width / math.tan(math.radians(0.5 * self.hfov_deg))

    @property
    def focal_v_px(self) -> float:
        """Vertical focal length in pixels (``focal_px`` for square pixels)."""
        if self.vfov_deg is None:
            return self.focal_px
        return 0.5 * self.height / math.tan(math.radians(0.5 * self.vfov_deg))
