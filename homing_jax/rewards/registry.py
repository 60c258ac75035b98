"""Registry of named reward systems.

A reward system is ``fn(inputs: RewardInputs, hyper: RewardHyper) -> (reward, terms)`` where
``terms`` is a dict of named float32 scalars (logged as ``reward/<name>``) and ``reward`` their
sum or the system's own combination. Register one with ``@register_reward("name")``; the
registry is a plain dict that rejects duplicates and lists the known names on a miss.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax

from homing_jax.rewards.inputs import RewardInputs

RewardFn = Callable[[RewardInputs, Any], tuple[jax.Array, dict[str, jax.Array]]]
_REWARDS: dict[str, RewardFn] = {}


def register_reward(name: str, *, overwrite: bool = False) -> Callable[[RewardFn], RewardFn]:
    """Decorator registering ``fn`` under ``name``.

    Args:
        name: the name used in configs (``reward=name``).
        overwrite: replace an existing entry (for interactive re-definition) instead of raising.

    Raises:
        ValueError: ``name`` is already registered and ``overwrite`` is False.
    """

    def deco(fn: RewardFn) -> RewardFn:
        if name in _REWARDS and not overwrite:
            raise ValueError(f"reward '{name}' is already registered")
        _REWARDS[name] = fn
        return fn

    return deco


def get_reward(name: str) -> RewardFn:
    """Return the reward system called ``name``.

    Raises:
        KeyError: unknown name; the message lists the known ones.
    """
    try:
        return _REWARDS[name]
    except KeyError:
        raise KeyError(f"unknown reward '{name}'; known: {', '.join(sorted(_REWARDS))}") from None


def list_rewards() -> list[str]:
    """Names of the registered reward systems."""
    return sorted(_REWARDS)
