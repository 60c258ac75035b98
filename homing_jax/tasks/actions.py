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


def describe_action(v: float, w: float) -> str:
    """A short name of a ``(linear-speed factor, angular speed rad/s)`` action: ``fwd`` /
    ``back`` / ``turn`` and the side it steers to with its rate (``w > 0``: left, counter-
    clockwise), or ``stop``; e.g. ``(1.0, -0.3)`` -> ``fwd right 0.3``."""
    move = "fwd" if v > 0 else "back" if v < 0 else ("turn" if w else "stop")
    side = f" {'left' if w > 0 else 'right'} {abs(w):g}" if w else ""
    return move + side


def action_names(name: str) -> tuple[str, ...]:
    """A name per action of the action set ``name`` (:func:`describe_action` of each pair;
    what episode videos label the Q-values with)."""
    return tuple(describe_action(v, w) for v, w in get_action_set(name))
