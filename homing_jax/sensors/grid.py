"""Former import path of the grid backend, kept for ``benchmarks/render.py`` only.

The backend is internal (:mod:`~homing_jax.sensors._grid`,
:mod:`~homing_jax.sensors._grid_shading`); nothing in the package imports this module. It goes
once the benchmark imports the private modules.
"""

from homing_jax.sensors._grid import cast_grid
from homing_jax.sensors._grid_shading import cast_grid_coded, cast_grid_lit, cast_grid_payload

__all__ = ["cast_grid", "cast_grid_coded", "cast_grid_lit", "cast_grid_payload"]
