"""The inert-key rule applied to overrides: a traced or static override that the built trainer
never reads is refused before anything compiles (``engine/inert.py`` declares what is inert;
:mod:`homing_jax.launch.overrides` classifies the keys)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from homing_jax.engine.inert import inert_static, unreached_hyper
from homing_jax.engine.loop import Trainer
from homing_jax.engine.trainer import Trainer as EngineTrainer
from homing_jax.engine.trainer_types import program_parts
from homing_jax.errors import UserError


def check_acting(
    trainer: Trainer, hyper: Any, hyper_overrides: Mapping[str, Any], axes: Any = ()
) -> None:
    """Refuse a traced override that ``trainer`` never reads (the inert-key rule).

    Any override the static config makes inert (``trainer.inert_hyper(None)``) is refused; one
    that the config's other values make inert (``trainer.inert_hyper(hyper)``, e.g. DSOM-Q's
    ``eps_l`` when ``n_b <= 0``) is refused when it is a swept axis (``axes``: the keys of a
    spec's grid and random axes), where it would repeat one result under several values; a
    fixed override or a case's setting of it stays allowed. A growth point the run never
    reaches (``engine/inert.py::unreached_hyper``) is refused however it is set. A trainer without
    ``inert_hyper`` (a user's own program) declares nothing.

    Raises:
        UserError: ``override 'learner.lr' does not act: learner.lr is set every move by
            adaptive_lr=true; set adaptive_lr=false to sweep it``.
    """
    declared = program_parts(trainer).inert_hyper
    if not hyper_overrides or not callable(declared):
        return
    if isinstance(trainer, EngineTrainer):  # a growth point the run never reaches, however set
        unreached = unreached_hyper(trainer, hyper)
        for key in hyper_overrides:
            if key in unreached:
                raise UserError(f"override '{key}' does not act: {unreached[key]}")
    by_static = declared(None)
    by_value = declared(hyper) if set(axes) & set(hyper_overrides) else {}
    for key in hyper_overrides:
        if key in by_static:
            raise UserError(f"override '{key}' does not act: {by_static[key]}")
        if key in axes and key in by_value:
            raise UserError(f"swept key '{key}' does not act in this config: {by_value[key]}")


def check_static_acting(trainer: Trainer, static: Mapping[str, Any]) -> None:
    """Refuse a static override naming a ``TrainStatic`` field the built trainer never reads
    (``trainer.inert_static()``: e.g. ``batch_size`` for an online learner), as a preset key of
    that name or as ``train.<field>`` of the generic preset.

    Raises:
        UserError: ``static key 'batch_size' does not act: batch_size is read only with ...``.
    """
    if not static or not isinstance(trainer, EngineTrainer):
        return
    inert = inert_static(trainer)
    nested = static.get("train") if isinstance(static.get("train"), Mapping) else {}
    explore = nested.get("exploration") if isinstance(nested.get("exploration"), Mapping) else {}
    keys = [*static, *(f"train.{k}" for k in nested)]
    keys += [f"train.exploration.{k}" for k in explore]
    for key in keys:
        field = key.removeprefix("train.")
        if field not in inert and f"exploration.{field}" in inert:  # a flat preset's name
            field = f"exploration.{field}"
        if field in inert:
            raise UserError(f"static key '{key}' does not act: {inert[field]}")
