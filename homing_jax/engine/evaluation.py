"""The evaluation protocol a trainer takes from its task (contract capabilities)."""

from __future__ import annotations

from typing import Any

from homing_jax.contract import ContractError, check_evaluator


def task_evaluator(task: Any, capabilities: frozenset[str], eval_episodes: int) -> Any:
    """The task's checked evaluator: ``task.evaluator(eval_episodes)`` (capability
    ``evaluator``; it may precompute on the host and has no traced parameters of its own), or
    the task itself (capability ``evaluate``).

    Raises:
        ContractError: the task declares neither.
    """
    if "evaluator" in capabilities:
        return check_evaluator(task.evaluator(eval_episodes))
    if "evaluate" in capabilities:
        return check_evaluator(task)
    raise ContractError(
        f"task {type(task).__name__} declares neither 'evaluator' nor 'evaluate' and no "
        "evaluator was given"
    )
