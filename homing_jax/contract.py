"""The contract between the generic trainer and the tasks and learners it binds.

A task or a learner is any object with the *required* members below, plus the members of the
*optional capabilities* it declares in ``capabilities`` (a frozenset of names). Both are checked
once, when a task or learner is built through the registry (``make_task``, ``make_learner``) and
again when a trainer binds them (:class:`~homing_jax.engine.trainer.Trainer`); a missing member
is a :class:`ContractError` naming the object, the member and what needs it. The trainer then
reads the checked record (:class:`TaskContract`, :class:`LearnerContract`), never the object's
attributes by probing.

Task, required: ``num_actions``, ``obs_spec``, ``default_hyper()``, ``reset(key, hyper,
model)``, ``step(key, state, action, hyper, model)``, ``static`` (with ``max_steps`` and
``autoreset``), ``success_metric`` (the name of the per-step metric that marks a success, or
None) and ``capabilities``. Task capabilities:

* ``"evaluator"`` -- ``evaluator(n_episodes)`` builds the test protocol (an object with
  ``evaluate``); ``"evaluate"`` -- the task is its own protocol, ``evaluate(key, policy, hyper,
  model)``;
* ``"relabel"`` -- ``relabel(transition, hyper)`` re-judges a recorded transition (fixed data
  sets), and ``relabel_reads``: the task hyper fields it reads;
* ``"layouts"`` -- ``layout_base_model``, ``sample_layouts``, ``layout_models``,
  ``renew_layouts`` (per-robot procedural rooms);
* ``"scene"`` -- ``scene`` (an MJX scene: its model is what ``step`` runs in);
* ``"scene_twin"`` -- ``scene_twin()``: a task without a scene that tabulates one (the facing
  perception table) returns the MJX task it stands for (same observations, actions and hyper),
  which episode videos run and draw;
* ``"inert_hyper"`` -- ``inert_hyper(hyper) -> {field: reason}``: the task's own hyper fields
  that this static config (or, where a value decides, ``hyper``) never reads (see below).

Learner, required: ``num_actions``, ``update_mode`` (``"replay"`` or ``"online"``),
``init``, ``default_hyper``, ``act``, ``update``, ``hyper_names`` (a :class:`HyperNames`: which
hyper fields are the learning rate, the discount and the own exploration rate; None where the
learner has none) and ``capabilities``. Learner capabilities: ``"action_mask"``
(``action_mask(state)``), ``"load_params"`` (``load_params(state, data)`` and
``params(state)``), ``"q_values"`` (``q_values(state, obs, hyper)``), ``"inert_hyper"``,
``"growth_points"`` (``growth_points(hyper) -> {field: update index}``: the hyper fields that
schedule a one-time change at an update count, such as DSOM-Q's ``n_b``; a value at or past the
run's last update is never reached, and an override of it is refused).

Optional on a task or on the trainer a preset returns (no capability: plain data):
``reference_levels``, a tuple of :class:`ReferenceLevel` -- the levels a learning curve is
compared to (the source documents' hand-made or reported scores), each naming the metrics on its
scale; ``curves.png`` draws those of its primary metric as labelled horizontal lines
(:func:`reference_levels` gathers them).

**The inert-key rule.** Every key a sweep varies must act. A hyper field that a static setting
makes inert is declared by the component that causes it: the learner (DQN: ``tau`` under hard
target copies), the task (a reward's weights it does not read), the exploration schedule (the
per-action decay under the ``episodic`` strategy) or the trainer (``learner.lr`` under
``adaptive_lr``). ``Trainer.inert_hyper()`` gathers them as dotted key -> reason, and the
launcher (``launch/overrides.py``) refuses an override of such a key before anything compiles.
"""

from __future__ import annotations

import dataclasses
from typing import Any


class ContractError(TypeError):
    """A task or learner lacks a member the contract (or a capability it declares) needs."""


@dataclasses.dataclass(frozen=True)
class HyperNames:
    """Which fields of a learner's hyper the trainer may read or write (None: absent).

    Attributes:
        lr: the learning rate (what an adaptive learning rate writes; the ``lr`` metric).
        gamma: the discount (n-step replay returns read it).
        epsilon: the learner's own exploration rate (``act`` with ``epsilon=None``).
    """

    lr: str | None = None
    gamma: str | None = None
    epsilon: str | None = None


TASK_REQUIRED = (
    "num_actions",
    "obs_spec",
    "default_hyper",
    "reset",
    "step",
    "static",
    "success_metric",
    "capabilities",
)
TASK_CAPABILITIES: dict[str, tuple[str, ...]] = {
    "evaluator": ("evaluator",),
    "evaluate": ("evaluate",),
    "relabel": ("relabel", "relabel_reads"),
    "layouts": ("layout_base_model", "sample_layouts", "layout_models", "renew_layouts"),
    "scene": ("scene",),
    "scene_twin": ("scene_twin",),
    "inert_hyper": ("inert_hyper",),
}
LEARNER_REQUIRED = (
    "num_actions",
    "update_mode",
    "init",
    "default_hyper",
    "act",
    "update",
    "hyper_names",
    "capabilities",
)
LEARNER_CAPABILITIES: dict[str, tuple[str, ...]] = {
    "action_mask": ("action_mask",),
    "load_params": ("load_params", "params"),
    "q_values": ("q_values",),
    "inert_hyper": ("inert_hyper",),
    "growth_points": ("growth_points",),
}


@dataclasses.dataclass(frozen=True)
class TaskContract:
    """A checked task: its declared capabilities and names (what the trainer reads)."""

    capabilities: frozenset[str]
    success_metric: str | None
    max_steps: int
    autoreset: str
    relabel_reads: tuple[str, ...] = ()


@dataclasses.dataclass(frozen=True)
class LearnerContract:
    """A checked learner: its declared capabilities, hyper names and inert fields."""

    capabilities: frozenset[str]
    names: HyperNames


@dataclasses.dataclass(frozen=True)
class EvaluatorContract:
    """A checked evaluation protocol: ``evaluate(key, policy, task_hyper, model[, eval_hyper])``,
    optionally ``eval_hyper()`` (its own traced parameters), ``task_reads`` (the task hyper
    fields it reads; None: any) and ``primary_metric`` (the key of its result that ranks runs,
    logged as ``eval/<key>``; None: the trainer's default)."""

    obj: Any
    eval_hyper: bool
    task_reads: tuple[str, ...] | None
    primary: str | None = None


@dataclasses.dataclass(frozen=True)
class ReferenceLevel:
    """A level to compare learning curves with: a source's hand-made or reported score.

    Attributes:
        value: the level, on the scale of ``metrics`` (e.g. a success rate in [0, 1]).
        label: what it is, in words (drawn beside the line: "paper: best hand-made policy").
        metrics: the metric names it is on the same scale as; a curve of any other metric
            never shows it.
    """

    value: float
    label: str
    metrics: tuple[str, ...]


def reference_levels(trainer: Any, metric: str) -> tuple[ReferenceLevel, ...]:
    """The reference levels of ``metric`` declared by ``trainer``'s preset
    (``trainer.info.reference_levels``) and by its task (attribute ``reference_levels``), in
    that order, without repeats."""
    from homing_jax.engine.trainer_types import preset_info

    out: list[ReferenceLevel] = []
    task = getattr(trainer, "task", None)
    owners = [(trainer, preset_info(trainer).reference_levels)]
    owners.append((task, getattr(task, "reference_levels", None)))
    for owner, refs in owners:
        for ref in refs or ():
            if not isinstance(ref, ReferenceLevel):
                raise ContractError(
                    f"{type(owner).__name__}.reference_levels must hold ReferenceLevel, got {ref!r}"
                )
            if metric in ref.metrics and ref not in out:
                out.append(ref)
    return tuple(out)


def _has(obj: Any, member: str) -> bool:
    try:
        getattr(obj, member)
    except AttributeError:
        return False
    return True


def _check(obj: Any, what: str, required, table: dict[str, tuple[str, ...]]) -> frozenset[str]:
    name = f"{what} {type(obj).__name__}"
    for member in required:
        if not _has(obj, member):
            raise ContractError(
                f"{name} has no '{member}' (required of every {what}; see homing_jax/contract.py)"
            )
    caps = obj.capabilities
    if not isinstance(caps, frozenset | set | tuple | list) or isinstance(caps, str):
        raise ContractError(f"{name}: 'capabilities' must be a frozenset of names, got {caps!r}")
    caps = frozenset(caps)
    unknown = caps - set(table)
    if unknown:
        raise ContractError(
            f"{name} declares unknown capabilities {sorted(unknown)}; known: {sorted(table)}"
        )
    for cap, members in table.items():
        for member in members if cap in caps else ():
            if not _has(obj, member):
                raise ContractError(f"{name} declares capability '{cap}' but has no '{member}'")
        if cap not in caps and cap != "scene" and callable(getattr(obj, members[0], None)):
            raise ContractError(
                f"{name} defines '{members[0]}' but does not declare '{cap}' in its "
                "capabilities (the trainer uses only declared capabilities)"
            )
    return caps


def check_task(task: Any) -> TaskContract:
    """Check ``task`` against the task contract.

    Raises:
        ContractError: a required member, or a member of a declared capability, is missing.
    """
    caps = _check(task, "task", TASK_REQUIRED, TASK_CAPABILITIES)
    static = task.static
    for member in ("max_steps", "autoreset"):
        if not _has(static, member):
            raise ContractError(f"task {type(task).__name__}: its 'static' has no '{member}'")
    metric = task.success_metric
    if metric is not None and not isinstance(metric, str):
        raise ContractError(f"task {type(task).__name__}: success_metric must be a str or None")
    return TaskContract(
        capabilities=caps,
        success_metric=metric,
        max_steps=int(static.max_steps),
        autoreset=str(static.autoreset),
        relabel_reads=tuple(task.relabel_reads) if "relabel" in caps else (),
    )


def check_learner(learner: Any) -> LearnerContract:
    """Check ``learner`` against the learner contract.

    Raises:
        ContractError: a required member, or a member of a declared capability, is missing.
    """
    caps = _check(learner, "learner", LEARNER_REQUIRED, LEARNER_CAPABILITIES)
    names = learner.hyper_names
    if not isinstance(names, HyperNames):
        raise ContractError(
            f"learner {type(learner).__name__}: hyper_names must be a HyperNames, got {names!r}"
        )
    return LearnerContract(capabilities=caps, names=names)


def check_evaluator(evaluator: Any) -> EvaluatorContract:
    """Check an evaluation protocol (a task's ``evaluator(n)``, the task itself, or one given).

    Raises:
        ContractError: it has no callable ``evaluate``.
    """
    if not callable(getattr(evaluator, "evaluate", None)):
        raise ContractError(f"evaluator {type(evaluator).__name__} has no 'evaluate'")
    reads = evaluator.task_reads if _has(evaluator, "task_reads") else None
    primary = evaluator.primary_metric if _has(evaluator, "primary_metric") else None
    if primary is not None and not isinstance(primary, str):
        raise ContractError(
            f"evaluator {type(evaluator).__name__}: primary_metric must be a str or None"
        )
    return EvaluatorContract(
        obj=evaluator,
        eval_hyper=callable(getattr(evaluator, "eval_hyper", None)),
        task_reads=None if reads is None else tuple(reads),
        primary=primary,
    )


__all__ = [
    "ContractError",
    "EvaluatorContract",
    "HyperNames",
    "LearnerContract",
    "ReferenceLevel",
    "TaskContract",
    "check_evaluator",
    "check_learner",
    "check_task",
    "reference_levels",
]
