"""Overrides checked against a preset before anything is built: types, counts, user code.

A sweep's configs (:mod:`homing_jax.launch.sweep_spec`) are split into static and traced
(hyper) overrides by the preset (:func:`~homing_jax.launch.presets.split_overrides`); here a
static key must keep its default's type (an integral float becomes the int), count keys
(``n_*``, ``*_every``, ``*_size``, ``*_per_chunk``, ``max_steps``) must be >= 1, and every
config gets the key of its static group. The user code a spec or ``--import`` names is imported
here too, its failures reported as :class:`~homing_jax.errors.UserError`.
"""

from __future__ import annotations

import dataclasses
import inspect
import json
import re
from pathlib import Path
from typing import Any

from homing_jax.engine.loop import Trainer
from homing_jax.errors import UserError, user_code
from homing_jax.launch import presets

# Static keys that count something: an integer >= 1 (0 or less would make an empty run).
_COUNT_KEY = re.compile(r"(^|\.)n_|_every$|_size$|_per_chunk$|^max_steps$")


def resolve_preset(p: str | presets.Preset | Trainer) -> presets.Preset:
    """A preset by name, a preset, or a trainer object wrapped as a preset."""
    if isinstance(p, str):
        return presets.get_preset(p)
    if isinstance(p, presets.Preset):
        return p
    # A trainer object (Python API): wrap it; it has no static keys to vary.
    return presets.Preset(getattr(p, "name", "trainer"), lambda: p)


def import_user_code(entries: list[str] | tuple[str, ...], origin: str = "import") -> None:
    """:func:`presets.import_user_code`, with a missing module or file, or one that raises, as a
    :class:`UserError` naming the entry (``origin`` says where it was asked for).

    Raises:
        UserError: ``"{origin} 'x.py' failed: x.py:3: ZeroDivisionError: ..."``.
    """
    for entry in entries:
        path = entry if entry.endswith(".py") else None
        if path is not None and not Path(path).is_file():
            raise UserError(f"{origin} '{entry}': no such file (expected a .py file)")
        try:
            with user_code(f"{origin} '{entry}'", path):
                presets.import_user_code([entry])
        except UserError as e:
            missing = e.__cause__
            if isinstance(missing, ModuleNotFoundError) and missing.name == entry.split(".")[0]:
                raise UserError(
                    f"{origin} '{entry}': no module named '{missing.name}' (expected an "
                    "importable module name or a .py file)"
                ) from None
            raise


def _default_of(key: str, preset: presets.Preset, trainer: Trainer) -> Any:
    # The value a static key has when not overridden: the preset's keyword default, else the
    # field of the trainer's static dataclass (presets taking **kwargs); None when unknown.
    param = inspect.signature(preset.fn).parameters.get(key)
    if param is not None and param.default is not inspect.Parameter.empty:
        return param.default
    static = getattr(trainer, "static", None)
    if dataclasses.is_dataclass(static) and key in {f.name for f in dataclasses.fields(static)}:
        return getattr(static, key)
    return None


def check_static(
    static: dict[str, Any], preset: presets.Preset, trainer: Trainer
) -> dict[str, Any]:
    """Check static overrides against their defaults before the preset sees them.

    A key whose default is an int must be an integer (an integral float such as TOML's ``2e4``
    becomes the int); count keys (``n_*``, ``*_every``, ``*_size``, ``*_per_chunk``,
    ``max_steps``) must be >= 1; rate-like keys >= 0 (:func:`presets.check_static_value`).

    Returns:
        ``static`` with integral floats of int keys made ints.

    Raises:
        UserError: the message names the key, its default and the value given.
    """
    out = dict(static)
    for key, value in static.items():
        presets.check_static_value(key, value)
        default = _default_of(key, preset, trainer)
        int_default = isinstance(default, int) and not isinstance(default, bool)
        count = bool(_COUNT_KEY.search(key))
        # an unknown default (a key a **kwargs preset passes on) is judged by its name
        wants_int = int_default or (default is None and count and isinstance(value, str | float))
        if wants_int and isinstance(value, float) and value.is_integer():
            value = out[key] = int(value)
        is_int = isinstance(value, int) and not isinstance(value, bool)
        if (wants_int and not is_int) or (count and is_int and value < 1):
            what = "an integer >= 1" if count else "an integer"
            since = f" (default {default})" if default is not None else ""
            raise UserError(
                f"static key '{key}' of preset '{preset.name}' must be {what}{since}, got {value!r}"
            )
    return out


def check_trainer(trainer: Trainer, preset: presets.Preset, static: dict[str, Any]) -> None:
    """Whatever keys a preset derives them from, a run needs a chunk of at least one iteration.

    Raises:
        UserError: ``n_chunks`` or ``iterations_per_chunk`` of the built trainer is below 1.
    """
    for attr in ("n_chunks", "iterations_per_chunk"):
        n = getattr(trainer, attr, 1)
        if not isinstance(n, int) or n < 1:
            raise UserError(
                f"preset '{preset.name}' with static overrides {static} gives {attr} = {n!r}; "
                "a run needs at least one chunk of at least one iteration"
            )


def classify(
    configs: list[dict[str, Any]], preset: presets.Preset, base_trainer: Trainer
) -> tuple[list[tuple[int, dict, dict, dict, str]], dict[str, dict[str, Any]]]:
    """Split and check every config's overrides, and key it by its static group (cheap: no
    trainer is built).

    Args:
        configs: the expanded configs (``sweep_spec.expand``); a ``case`` key is a label.
        preset: the preset; base_trainer: its trainer with no overrides (the defaults).

    Returns:
        ``(items, groups)``: per config ``(config_id, overrides, static, hyper_overrides,
        group_key)``, and each group key's static overrides, in first-seen order.

    Raises:
        KeyError, ValueError: a bad key or value, prefixed with the config it is in.
    """
    items, keys = [], {}
    for cid, overrides in enumerate(configs):
        try:
            applied = {k: v for k, v in overrides.items() if k != "case"}  # a case's label
            static, hyper_ov = presets.split_overrides(applied, preset, base_trainer)
            static = check_static(static, preset, base_trainer)
        except (KeyError, ValueError) as e:
            msg = e.args[0] if e.args else str(e)
            raise type(e)(f"config {cid} {overrides}: {msg}") from e
        gkey = json.dumps(static, sort_keys=True, default=str)
        keys.setdefault(gkey, static)
        items.append((cid, overrides, static, hyper_ov, gkey))
    return items, keys
