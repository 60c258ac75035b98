"""The facing arena's perception tables on disk: rendered once, then read from a cache.

:func:`cached_table` returns the table of :func:`~homing_jax.tasks.facing.perception_table`
for an arena and retina, reading the packaged copy (``train/facing_cache``) or the user cache
(``resources.cache_file``) and rendering it with the MJX camera only when neither has it; the
write is atomic, so a killed run never leaves a torn file behind.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import jax.numpy as jnp
import numpy as np

from homing_jax import resources
from homing_jax.tasks.facing import RETINA5, PerceptionTable, make_facing, perception_table


def save_table(path: str, table: PerceptionTable) -> None:
    """Write a table to an ``.npz`` file (host side)."""
    from homing_jax.io.checkpoint import savez_atomic

    savez_atomic(path, **{k: np.asarray(v) for k, v in dataclasses.asdict(table).items()})


def load_table(path: str) -> PerceptionTable:
    """Read a table written by :func:`save_table`."""
    with np.load(path) as z:
        return PerceptionTable(**{k: jnp.asarray(z[k]) for k in z.files})


CACHE_DIR = resources.data_dir("facing_cache")  # packaged, read only: see resources.cache_file


def cached_table(
    step_deg: float = 0.25,
    cache_dir: Path = CACHE_DIR,
    stripes: int = 3,
    scene: str = "facing_arena",
) -> PerceptionTable:
    """The perception table of a facing arena, rendered once and cached.

    Args:
        step_deg: yaw step of the grid.
        cache_dir: where to read or write it (see ``resources.cache_file``).
        stripes: 3 (the paper's retina, ``table_<step>deg.npz``) or 5 (:data:`RETINA5`,
            ``table5_<step>deg.npz``). The 5-stripe table's dims 0-2 *are* the 3-stripe
            table's (only the outer stripes are rendered anew), so every score is unchanged.
        scene: the arena (``facing_arena``; others, e.g. ``facing_arena_paper``, are cached
            as ``table[5]_<scene>_<step>deg.npz``).
    """
    if stripes not in (3, 5):
        raise ValueError(f"stripes must be 3 or 5, got {stripes}")
    stem = "table" if stripes == 3 else "table5"
    tag = "" if scene == "facing_arena" else f"{scene}_"
    path = resources.cache_file(f"{stem}_{tag}{step_deg:g}deg.npz", cache_dir)
    if path.is_file():
        return load_table(str(path))
    if stripes == 3:
        table = perception_table(make_facing(scene), step_deg)
    else:
        five = perception_table(make_facing(scene, retina=RETINA5), step_deg)
        three = cached_table(step_deg, cache_dir, 3, scene).retina
        table = five.replace(retina=jnp.concatenate([three, five.retina[:, 3:]], axis=1))
    path.parent.mkdir(parents=True, exist_ok=True)
    save_table(str(path), table)
    return table
