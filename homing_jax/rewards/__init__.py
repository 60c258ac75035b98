"""Reward systems: :class:`RewardInputs`, the registry and the report's named systems."""

from homing_jax.rewards import library as _library  # noqa: F401  (registers the systems)
from homing_jax.rewards.inputs import RewardInputs
from homing_jax.rewards.library import RewardHyper
from homing_jax.rewards.registry import (
    check_reward_output,
    checked_reward,
    get_reward,
    list_rewards,
    register_reward,
    reward_hyper,
    reward_reads,
    unread_reward_fields,
)

__all__ = [
    "RewardHyper",
    "RewardInputs",
    "check_reward_output",
    "checked_reward",
    "get_reward",
    "list_rewards",
    "register_reward",
    "reward_reads",
    "reward_hyper",
    "unread_reward_fields",
]
