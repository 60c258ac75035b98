"""The homing task's named discrete action sets: each action a (linear-speed factor, angular
speed rad/s) pair for the differential drive (``HomingStatic.action_set``)."""

from __future__ import annotations

# Named discrete action sets: tuples of (linear-speed factor, angular speed rad/s).
ACTION_SETS: dict[str, tuple[tuple[float, float], ...]] = {
    # the report's final approach: constant linear speed, five steering rates
    "steer5": ((1.0, -0.6), (1.0, -0.3), (1.0, 0.0), (1.0, 0.3), (1.0, 0.6)),
    # the earlier three steering rates
    "steer3": ((1.0, -0.3), (1.0, 0.0), (1.0, 0.3)),
    # the first approach: forward, backward, rotate left/right, stop
    "basic": ((1.0, 0.0), (-1.0, 0.0), (0.0, 0.6), (0.0, -0.6), (0.0, 0.0)),
}


def get_action_set(name: str) -> tuple[tuple[float, float], ...]:
    """Return the action set ``name`` (a KeyError lists the known names)."""
    if name not in ACTION_SETS:
        raise KeyError(f"unknown action set '{name}'; known: {', '.join(sorted(ACTION_SETS))}")
    return ACTION_SETS[name]
