"""The generic preset: any registered task x any registered learner, built by ``make_trainer``.

Its static keys are three tables, set with dotted keys (``task.name = "homing"``) or TOML
tables::

    preset = "generic"
    [overrides]
    task = { name = "my_corridor", length = 8 }        # a registered task + its factory's keywords
    learner = { name = "dqn", network = "mlp" }        # a registered learner + its builder's
    train = { n_envs = 4, steps_per_chunk = 200 }      # fields of TrainStatic
    "learner.lr" = 1e-3                                # traced keys as for any preset

Two more tables are optional slots: ``data`` (a registered data-set kind and its factory's
keywords: a fixed transition set instead of robots acting, ``train.data = "dataset"``) and
``eval`` (a registered evaluator kind: the test protocol instead of the task's own). The
facing study is written this way (``experiments/facing/slots.py``)::

    task = { name = "facing_table", calibration = "paper_rule" }
    learner = { name = "dsom_q" }
    data = { name = "facing_samples", collect = "rule" }
    eval = { name = "facing_paper" }

Defaults live in one place each: the task factory's, the learner builder's, and
:class:`~homing_jax.engine.trainer_types.TrainStatic`'s. ``train.exploration`` is a table of
:class:`~homing_jax.learners.exploration.ExplorationStatic` fields (absent: the learner's own
exploration; ``strategy = "linear_steps"``: epsilon linear over the first ``fraction`` of the
run's env steps, then held), ``train.layouts`` one of ``LayoutStatic`` fields. A task or
learner registered in a user's file (``imports = ["my_task.py"]``) is sweepable with no
package edit.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

from homing_jax.engine.trainer import Trainer, TrainStatic, make_trainer, stacked_obs_spec
from homing_jax.engine.trainer_types import FixedData, PresetInfo
from homing_jax.learners.exploration import ExplorationStatic
from homing_jax.registry import DATASETS, EVALUATORS, make_learner, make_task


def _frozen(d: Mapping[str, Any]) -> dict[str, Any]:
    # TOML gives lists; static configs must stay hashable
    return {k: tuple(v) if isinstance(v, list) else v for k, v in d.items()}


def train_static(train: Mapping[str, Any] | None, name: str = "generic") -> TrainStatic:
    """A :class:`TrainStatic` from a table of its fields (nested tables for ``exploration`` and
    ``layouts``)."""
    fields = {"name": name, **dict(train or {})}
    if isinstance(fields.get("exploration"), Mapping):
        fields["exploration"] = ExplorationStatic(**fields["exploration"])
    layouts = fields.get("layouts")
    if "layouts" in fields and not layouts:  # False, {}, None: off
        fields["layouts"] = None
    elif layouts is True or isinstance(layouts, Mapping):
        from homing_jax.tasks.layouts import LayoutStatic

        fields["layouts"] = (
            LayoutStatic(**_frozen(layouts)) if layouts is not True else (LayoutStatic())
        )
    static = TrainStatic(**fields)
    explore = static.exploration
    if explore is not None and explore.strategy == "linear_steps" and not explore.total_steps:
        # the run's env steps: what the step schedule's fraction is a part of
        total = static.n_envs * static.steps_per_chunk * static.n_chunks
        static = dataclasses.replace(
            static, exploration=dataclasses.replace(explore, total_steps=total)
        )
    return static


def generic_parts(
    task: Mapping[str, Any] | None = None,
    learner: Mapping[str, Any] | None = None,
    train: Mapping[str, Any] | None = None,
    env: Any = None,
    name: str = "generic",
) -> tuple[Any, Any, TrainStatic]:
    """``(task, learner, train_static)`` of the three tables (see :func:`generic`); ``env``: a
    prebuilt task instead of the ``task`` table's.

    Raises:
        ValueError: ``resample_layouts`` with a task that restarts a collided episode from its
            start (a new room each episode leaves no start to return to).
    """
    t = _frozen(task or {})
    if env is None:
        env = make_task(t.pop("name", "homing"), t.pop("scene", None), **t)
    static = train_static(train, name)
    if static.resample_layouts and getattr(env.static, "collision_reset", None) == "initial":
        raise ValueError(
            "resample_layouts gives every episode a new room, so the robot cannot be reset "
            "to its initial position after a collision: set collision_reset='new'"
        )
    lk = dict(learner or {})
    lname = lk.pop("name", "dqn")
    if isinstance(lk.get("network_kwargs"), Mapping):
        lk["network_kwargs"] = _frozen(lk["network_kwargs"])
    agent = make_learner(lname, stacked_obs_spec(env, static.stack), env.num_actions, **lk)
    return env, agent, static


def generic_slots(
    env: Any, data: Mapping[str, Any] | None = None, evaluation: Mapping[str, Any] | None = None
) -> tuple[FixedData | None, Any]:
    """``(fixed_data, evaluator)`` of the ``data`` and ``eval`` tables for the task ``env``
    (None where a table is absent): ``name`` picks the registered kind, the other entries are
    its factory's keywords.

    Raises:
        KeyError: an unknown kind (the message lists the known ones).
        TypeError: a factory does not return a :class:`FixedData`.
    """
    fixed = ev = None
    if data:
        d = _frozen(data)
        fixed = DATASETS.get(d.pop("name", "facing_samples"))(env, **d)
        if not isinstance(fixed, FixedData):
            raise TypeError(f"a data-set factory must return a FixedData, got {type(fixed)}")
    if evaluation:
        e = _frozen(evaluation)
        ev = EVALUATORS.get(e.pop("name", "facing_paper"))(env, **e)
    return fixed, ev


def with_data_source(train: Mapping[str, Any] | None, data: Any) -> dict[str, Any]:
    """The ``train`` table with ``data = "dataset"`` when a ``data`` table is given.

    Raises:
        ValueError: a ``data`` table beside ``train.data = "env"`` (the set would not act).
    """
    out = dict(train or {})
    if data:
        if out.get("data", "dataset") != "dataset":
            raise ValueError(
                f"a data table trains on a fixed set: train.data = {out['data']!r} would "
                "leave it unread; drop train.data or the data table"
            )
        out["data"] = "dataset"
    return out


def generic(
    task: Mapping[str, Any] | None = None,
    learner: Mapping[str, Any] | None = None,
    train: Mapping[str, Any] | None = None,
    data: Mapping[str, Any] | None = None,
    eval: Mapping[str, Any] | None = None,  # noqa: A002 - the table's name in specs
) -> Trainer:
    """Any registered task x learner (keys task.*, learner.*, train.*, data.*, eval.*), by
    make_trainer.

    Args:
        task: ``name`` (a registered task; default ``"homing"``), ``scene`` and the task
            factory's static keywords (``obs``, ``reward``, ``max_steps``, ...).
        learner: ``name`` (a registered learner; default ``"dqn"``) and its builder's static
            keywords (DQN: ``network``, ``network_kwargs``, ``loss``, ``target_update``, ...).
        train: fields of ``TrainStatic`` (``n_envs``, ``steps_per_chunk``, ``n_chunks``,
            ``batch_size``, ``learning_starts``, ``exploration``, ``adaptive_lr``, ...).
        data: ``name`` (a registered data-set kind, ``registry.register_dataset``; default
            ``"facing_samples"``) and its factory's keywords: train on fixed sets.
        eval: ``name`` (a registered evaluator kind, ``registry.register_evaluator``; default
            ``"facing_paper"``) and its factory's keywords: the test instead of the task's.
    """
    env, agent, static = generic_parts(task, learner, with_data_source(train, data))
    fixed, evaluator = generic_slots(env, data, eval)
    return bind(env, agent, static, fixed, evaluator)


def bind(
    env: Any,
    agent: Any,
    static: TrainStatic,
    fixed: FixedData | None = None,
    evaluator: Any = None,
    info: PresetInfo | None = None,
) -> Trainer:
    """``make_trainer`` of the generic parts and slots, named ``static.name``; the data set's
    ``validate`` becomes ``info.validate``."""
    validate = None if fixed is None else fixed.validate
    return make_trainer(
        env,
        agent,
        static,
        dataset=None if fixed is None else list(fixed.sets),
        evaluator=evaluator,
        name=static.name,
        info=dataclasses.replace(info or PresetInfo(), validate=validate),
    )
