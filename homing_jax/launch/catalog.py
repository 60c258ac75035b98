"""What exists, for ``homing-jax list``: every registry's names, read without starting JAX.

A registry filled when its module is imported (rewards, networks, homing observation modes) is
read from that module's source (``registry.registered_in_source``) until the module is
imported; then from the registry itself, which also holds what user code registered.
"""

from __future__ import annotations

import sys


def _registered(module: str, callees: tuple[str, ...], live) -> list[str]:
    # The names a module registers: ``live()`` (its registry) when the module is imported
    # already (user code may have added some), else read from its source, so that `list`
    # imports no JAX.
    from homing_jax.registry import registered_in_source

    return live() if module in sys.modules else registered_in_source(module, callees)


def _live_rewards() -> list[str]:
    from homing_jax.rewards import list_rewards

    return list_rewards()


def _live_networks() -> list[str]:
    from homing_jax.learners.networks import network_names

    return network_names()


def _live_observations() -> list[str]:
    from homing_jax.tasks.homing import OBSERVATIONS

    return OBSERVATIONS.names()


def catalog() -> dict[str, list[str]]:
    """What ``homing-jax list`` prints: every kind's registered names, read without importing
    JAX, MuJoCo or a preset's module (``presets``: aligned ``name  description`` lines)."""
    from homing_jax.launch.presets import list_presets
    from homing_jax.registry import LEARNERS, TASKS
    from homing_jax.resources import list_scenes
    from homing_jax.tasks.actions import ACTION_SETS

    presets = list_presets(load=False)
    width = max(map(len, presets), default=0)
    return {
        "tasks": TASKS.names(),
        "scenes": list_scenes(),
        "rewards": _registered("homing_jax.rewards.library", ("register_reward",), _live_rewards),
        "learners": LEARNERS.names(),
        "networks": _registered(
            "homing_jax.learners.networks", ("_NETWORKS.register",), _live_networks
        ),
        "action sets": sorted(ACTION_SETS),
        "homing obs": _registered(
            "homing_jax.tasks.homing_obs", ("register_observation",), _live_observations
        ),
        "presets": [f"{name:<{width}}  {desc}".rstrip() for name, desc in presets.items()],
    }
