"""Override classification, the one place it happens: static, traced, or refused.

Every ``key = value`` of ``train``, ``sweep`` and the Python API is classified here against the
preset's trainer, before anything compiles:

* a key naming a leaf of ``trainer.default_hyper()`` (dotted through dataclass fields and dict
  keys, e.g. ``learner.lr``) is *traced*: vmapped in one program (:func:`split_overrides`);
* a keyword of the preset function (or, for presets taking ``**kwargs``, a declared static key
  of its trainer) is *static*: one compile per distinct value; it must keep its default's type
  (an integral float becomes the int) and count keys (``n_*``, ``*_every``, ``*_size``,
  ``*_per_chunk``, ``max_steps``, ``max_moves``, ``eval_episodes``, ``eval_repeats``) must be
  >= 1 (:func:`check_static`);
* a traced key the built trainer declares inert (``trainer.inert_hyper(hyper)``, see
  ``engine/inert.py``: e.g. ``learner.lr`` under ``adaptive_lr``) is *refused*, with the reason
  naming both keys (``launch/acting.py``); so is anything unknown, listing the known keys.

Values are checked and cast per leaf (:func:`apply_hyper`); the user code a spec or
``--import`` names is imported here too, its failures reported as
:class:`~homing_jax.errors.UserError`.
"""

from __future__ import annotations

import dataclasses
import inspect
import json
import re
from collections.abc import Mapping
from typing import Any

from homing_jax.engine.loop import Trainer, hyper_leaves
from homing_jax.engine.trainer_types import preset_info, program_parts
from homing_jax.errors import UserError
from homing_jax.launch import presets
from homing_jax.launch.acting import check_acting, check_static_acting
from homing_jax.launch.budget import check_learning_starts
from homing_jax.launch.presets import Preset, get_preset
from homing_jax.launch.suggest import did_you_mean, table_entry, table_keys
from homing_jax.launch.user_imports import import_user_code  # noqa: F401  (public here too)
from homing_jax.launch.values import apply_hyper, check_static_value

# Static keys that count something: an integer >= 1 (0 or less would make an empty run).
_COUNT_KEY = re.compile(
    r"(^|\.)n_|_every$|_size$|_per_chunk$|^max_(steps|moves)$|^eval_(episodes|repeats)$"
)


def resolve_preset(p: str | presets.Preset | Trainer) -> presets.Preset:
    """A preset by name, a preset, or a trainer object wrapped as a preset."""
    if isinstance(p, str):
        return presets.get_preset(p)
    if isinstance(p, presets.Preset):
        return p
    # A trainer object (Python API): wrap it; it has no static keys to vary.
    return presets.Preset(getattr(p, "name", "trainer"), lambda: p)


def _default_of(key: str, preset: presets.Preset, trainer: Trainer) -> Any:
    # The value a static key has when not overridden: the preset's keyword default, else the
    # field of the trainer's static dataclass (presets taking **kwargs); None when unknown.
    param = inspect.signature(preset.fn).parameters.get(key)
    if param is not None and param.default is not inspect.Parameter.empty:
        return param.default
    info = preset_info(trainer)
    if isinstance(info.static_defaults, dict) and key in info.static_defaults:
        return info.static_defaults[key]  # what a flat preset runs with (DQN homing)
    static = program_parts(trainer).static
    if dataclasses.is_dataclass(static) and key in {f.name for f in dataclasses.fields(static)}:
        return getattr(static, key)
    return None


def check_static(
    static: dict[str, Any], preset: presets.Preset, trainer: Trainer
) -> dict[str, Any]:
    """Check static overrides against their defaults before the preset sees them.

    A key whose default is a boolean must be ``true`` or ``false``; one whose default is an
    int must be an integer (an integral float such as TOML's ``2e4`` becomes the int); count
    keys (``n_*``, ``*_every``, ``*_size``, ``*_per_chunk``, ``max_steps``, ``max_moves``,
    ``eval_episodes``, ``eval_repeats``) must be >= 1; values in their certain ranges
    (:func:`check_static_value`).

    Returns:
        ``static`` with integral floats of int keys made ints.

    Raises:
        UserError: the message names the key, its default and the value given.
    """
    out = dict(static)
    for key, value in static.items():
        check_static_value(key, value)
        default = _default_of(key, preset, trainer)
        if isinstance(default, bool) and not isinstance(value, bool):
            raise UserError(
                f"static key '{key}' of preset '{preset.name}' must be true or false "
                f"(default {str(default).lower()}), got {value!r}"
            )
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
    check_static_acting(trainer, static)
    for attr in ("n_chunks", "iterations_per_chunk"):  # the loop contract's members
        n = trainer.n_chunks if attr == "n_chunks" else trainer.iterations_per_chunk
        if not isinstance(n, int) or n < 1:
            raise UserError(
                f"preset '{preset.name}' with static overrides {static} gives {attr} = {n!r}; "
                "a run needs at least one chunk of at least one iteration"
            )
    check_learning_starts(trainer)


def classify(
    configs: list[dict[str, Any]], preset: presets.Preset, base_trainer: Trainer
) -> tuple[list[tuple[int, dict, dict, dict, str]], dict[str, dict[str, Any]]]:
    """Split and check every config's overrides, and key it by its static group (cheap: no
    trainer is built).

    Args:
        configs: the expanded configs (``sweep_plan.expand``); a ``case`` key is a label.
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
            static, hyper_ov = split_overrides(applied, preset, base_trainer, lenient=True)
            static = check_static(static, preset, base_trainer)
        except (KeyError, ValueError) as e:
            msg = e.args[0] if e.args else str(e)
            raise type(e)(f"{msg} (config {cid}: {str(overrides)[:200]})") from e
        gkey = json.dumps(static, sort_keys=True, default=str)
        keys.setdefault(gkey, static)
        items.append((cid, overrides, static, hyper_ov, gkey))
    return items, keys


_SELECTORS = ("name", "scene", "calibration")  # entries that pick what a table builds


def _selected(static: Mapping[str, Any]) -> dict[str, Any]:
    """``static`` with each table cut to its selectors: a table's entries are judged against
    the trainer its selectors (name, scene, a facing task's calibration, which picks its
    arena) build."""
    return {
        k: {n: v[n] for n in _SELECTORS if n in v} if isinstance(v, dict) else v
        for k, v in static.items()
    }


def settle(
    overrides: Mapping[str, Any], preset: Preset, static: dict[str, Any], build
) -> tuple[dict[str, Any], dict[str, Any]]:
    """Re-split a config's overrides against the trainer its static keys build (``build(static)
    -> trainer``) until the split is stable: a preset whose traced keys depend on a static
    choice (``generic``: ``task.name`` picks the task, hence its hyper) is classified against
    the trainer it will run, not the preset's default one.

    Raises:
        KeyError: the split does not settle (a key flips between static and traced).
    """
    applied = {k: v for k, v in overrides.items() if k != "case"}
    static = _selected(static)
    for _ in range(4):
        try:
            trainer = build(static)
        except KeyError as e:
            if (unknown := _unknown_static(e, static, applied, preset, build)) is None:
                raise
            raise unknown from e
        new, hyper = split_overrides(applied, preset, trainer)
        new = check_static(new, preset, trainer)
        if new == static:
            return static, hyper
        static = new
    raise KeyError(f"overrides {dict(overrides)} split differently on every build: {static}")


def _unknown_key(key: str, preset: Preset, trainer: Trainer) -> KeyError:
    static_known, _ = static_keys(preset, trainer)
    hyper_known = sorted(hyper_leaves(trainer.default_hyper()))
    known = {*hyper_known, *static_known, *table_keys(static_known, trainer)}
    hint = did_you_mean(key, known) if "," not in key else ""
    return KeyError(
        f"unknown override key '{key}' for preset '{preset.name}'{hint}; "
        f"hyper keys: {', '.join(hyper_known) or '-'}; "
        f"static keys: {', '.join(sorted(static_known)) or '-'}"
    )


def _unknown_static(
    e: KeyError, static: Mapping[str, Any], overrides: Mapping[str, Any], preset: Preset, build
) -> KeyError | None:
    """A ``**kwargs`` preset's refusal of a static key it does not take, as the unknown-key
    error naming the override and the known keys (None for any other error)."""
    m = re.search(r"unexpected keyword argument '([^']+)'", str(e.__cause__ or ""))
    name = m and (m.group(1) if m.group(1) in static else table_entry(m.group(1), static))
    if not name:  # neither a static key nor an entry of a static table (train.n_env)
        return None
    entry = f"{name}.{m.group(1)}"  # the table entry the factory refused, when it is one
    keys = [entry] if entry in overrides else []
    keys = keys or [k for k in overrides if k == name or k.startswith(name + ".")] or [name]
    # judged against the trainer the tables' selectors build (task.name: that task's keys)
    rest = {k: v for k, v in static.items() if k != name}  # without the refused key
    return _unknown_key(", ".join(keys), preset, build(_selected(rest)))


def static_keys(preset: Preset, trainer: Trainer) -> tuple[set[str], bool]:
    """Known static keys, and whether the preset takes ``**kwargs`` (then any plain name).

    The known keys are the preset's named parameters plus, when it takes ``**kwargs``, the
    fields of ``trainer.static`` (a dataclass). Other plain names are passed on to a
    ``**kwargs`` preset, which is the judge: it raises on a bad one, before any compile.
    """
    params = inspect.signature(preset.fn).parameters.values()
    keys = {p.name for p in params if p.kind not in (p.VAR_KEYWORD, p.VAR_POSITIONAL)}
    var_kw = any(p.kind == p.VAR_KEYWORD for p in params)
    info = preset_info(trainer)
    static = program_parts(trainer).static
    if var_kw and info.static_keys:
        keys |= set(info.static_keys)
    elif var_kw and dataclasses.is_dataclass(static):
        keys |= {f.name for f in dataclasses.fields(static)}
    return keys, var_kw


def _plain_default(key: str, preset: Preset, trainer: Trainer) -> bool:
    """Whether static ``key`` defaults to a plain value (a name, a number) in the preset or the
    trainer's builder: then ``key.x`` cannot be an entry of it."""
    info = preset_info(trainer)
    for fn in (preset.fn, info.builder):
        try:
            p = inspect.signature(fn).parameters.get(key)
        except (TypeError, ValueError):
            continue
        if p is not None and p.default is not p.empty:
            return isinstance(p.default, str | int | float | bool)
    declared = (info.static_defaults or {}).get(key)  # a flat-key preset's (its values)
    return isinstance(declared, str | int | float | bool)


def split_overrides(
    overrides: Mapping[str, Any], preset: Preset, trainer: Trainer, lenient: bool = False
) -> tuple[dict[str, Any], dict[str, Any]]:
    """Split dotted overrides into ``(static, hyper)`` for the built ``trainer``.

    ``lenient``: a dotted key under a traced head that ``trainer`` lacks stays traced, for
    :func:`settle` to judge on the trainer the static keys build (a reward's own weights).

    Raises:
        KeyError: a key is neither a hyper leaf nor a static key; lists both.
    """
    hyper_known = hyper_leaves(trainer.default_hyper())
    static_known, open_ended = static_keys(preset, trainer)
    static, hyper = {}, {}
    for key, value in overrides.items():
        head, _, rest = key.partition(".")
        if key in hyper_known:
            hyper[key] = value
        elif key in static_known or (open_ended and "." not in key):
            static[key] = value
        elif (
            rest
            and (head not in static_known or _plain_default(head, preset, trainer))
            and any(k.startswith(head + ".") for k in hyper_known)
        ):
            # a typo of a leaf (not an entry of a static table: a plain static value has none)
            if lenient:  # judged by settle() on the trainer the static keys build
                hyper[key] = value
                continue
            known = ", ".join(k for k in sorted(hyper_known) if k.startswith(head + "."))
            hint = did_you_mean(key, hyper_known)
            raise KeyError(f"unknown override key '{key}'{hint}; known {head}.* keys: {known}")
        elif rest and key not in hyper_known and (head in static_known or open_ended):
            # a TOML table value of a static key (network_kwargs = {hidden_sizes = [..]}),
            # flattened by the spec reader: nest it back
            node = static.setdefault(head, {})
            if not isinstance(node, dict):
                raise KeyError(f"override '{key}': '{head}' is set both as a value and a table")
            *parents, leaf = rest.split(".")
            for part in parents:
                node = node.setdefault(part, {})
            node[leaf] = value
        else:
            raise _unknown_key(key, preset, trainer)
    return static, hyper


# ---------------------------------------------------------------------------- resolve


def resolve(
    preset: str | Preset, overrides: Mapping[str, Any] | None = None
) -> tuple[Trainer, Any, dict[str, Any], dict[str, Any]]:
    """Build a preset with overrides: ``(trainer, hyper, static_overrides, hyper_overrides)``.

    Everything is checked here, before anything is compiled: unknown keys, value types and
    signs, inert keys (:func:`check_acting`), then the trainer's own ``validate(hyper)`` hook
    when it has one.
    """
    preset = get_preset(preset) if isinstance(preset, str) else preset
    overrides = dict(overrides or {})
    trainer, preset_hyper = preset.build()
    static, hyper_ov = split_overrides(overrides, preset, trainer, lenient=True)
    if not static:  # nothing rebuilds the trainer: every key is judged against this one
        static, hyper_ov = split_overrides(overrides, preset, trainer)
    for k, v in static.items():
        check_static_value(k, v)
    if static:
        built = {}

        def build(st):
            key = json.dumps(st, sort_keys=True, default=str)
            built[key] = built.get(key) or preset.build(**st)
            return built[key][0]

        static, hyper_ov = settle(overrides, preset, static, build)
        trainer, preset_hyper = built[json.dumps(static, sort_keys=True, default=str)]
    hyper = apply_hyper(apply_hyper(trainer.default_hyper(), preset_hyper), hyper_ov)
    check_acting(trainer, hyper, hyper_ov)
    check_static_acting(trainer, static)
    validate = preset_info(trainer).validate
    if validate is not None:
        validate(hyper)
    return trainer, hyper, static, hyper_ov
