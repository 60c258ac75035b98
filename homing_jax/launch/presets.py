"""Named experiment presets and the resolution of ``key=value`` overrides.

A *preset* is a function of keyword arguments (the static config: shapes, names, program
choices such as ``reward="max_distance"`` or ``n_envs=64``) returning a :class:`Trainer`, or
``(trainer, hyper_overrides)`` where ``hyper_overrides`` maps dotted hyper keys to values::

    from homing_jax.launch.presets import register_preset

    @register_preset("my_dqn", description="DQN homing, my defaults")
    def my_dqn(reward: str = "max_distance", n_envs: int = 64, **static):
        return build_dqn_homing(DQNHomingStatic(reward=reward, n_envs=n_envs, **static)), {}

The built-in presets (``training/dqn_presets.py``, ``training/facing_presets.py``) are entries
of :data:`PRESETS` from the start, imported on first lookup; a name taken by a built-in or an
earlier registration is refused unless ``replace=True``. Third-party code calls
:func:`register_preset` (directly or in a file named by ``imports``) before running a sweep.

Override keys are classified against the built trainer: a key naming a leaf of
``trainer.default_hyper()`` (dotted through dataclass fields and dict keys, e.g.
``learner.lr``) is *traced* (vmapped in one program); a keyword of the preset function (or, for
presets taking ``**kwargs``, a field of ``trainer.config``) is *static* (one compile per
distinct value). Anything else is an error that lists both sets of known keys.
"""

from __future__ import annotations

import dataclasses
import importlib
import importlib.util
import inspect
import math
import os
import sys
from collections.abc import Callable, Mapping
from typing import Any

import jax
import numpy as np

from homing_jax.engine.loop import Trainer
from homing_jax.registry import Registry

PresetFn = Callable[..., Any]

_SETTINGS = ("3a_eps0.05", "3a_eps0.1", "5a_eps0.05", "5a_eps0.1", "dev_nb5000_eps0.1to0.01",
             "dev_nb5000_eps0.1", "dev_nb10000_eps0.1", "dev_nb15000_eps0.1")  # fmt: skip
_BUILTINS = {
    "dqn_homing": "homing_jax.training.dqn_presets:generic",
    "dqn_room8_table1": "homing_jax.training.dqn_presets:table1",
    "dqn_partitions_table2": "homing_jax.training.dqn_presets:table2",
    "dqn_batch_size": "homing_jax.training.dqn_presets:batch_table",
    "dqn_fast": "homing_jax.training.dqn_presets:fast",
    "facing": "homing_jax.training.facing_presets:facing",
    "dqn_facing": "homing_jax.training.facing_presets:dqn_facing",
    "facing_perceptual_growth": "homing_jax.training.facing_presets:facing_perceptual_growth",
    **{f"facing_{s}": "homing_jax.training.facing_presets:facing_" + s.replace(".", "_")
       for s in _SETTINGS},
}  # fmt: skip


@dataclasses.dataclass(frozen=True)
class Preset:
    """A registered preset: its name, builder function and one-line description."""

    name: str
    fn: PresetFn
    description: str = ""

    def build(self, **static: Any) -> tuple[Trainer, dict[str, Any]]:
        """Call the builder with static overrides; normalise its result to a pair."""
        try:
            out = self.fn(**static)
        except TypeError as e:
            # Typically "unexpected keyword argument 'x'": an unknown static key.
            raise KeyError(f"preset '{self.name}' rejected static overrides {static}: {e}") from e
        if isinstance(out, tuple):
            trainer, hyper_overrides = out
            return trainer, dict(hyper_overrides or {})
        return out, {}


PRESETS = Registry("preset", _BUILTINS)
"""Preset builders: ``fn(**static) -> trainer`` or ``(trainer, hyper_overrides)``."""


def register_preset(
    name: str,
    fn: PresetFn | None = None,
    *,
    description: str = "",
    replace: bool = False,
) -> Any:
    """Register ``fn`` as preset ``name``; usable as ``@register_preset("name")`` too.

    Raises:
        ValueError: ``name`` exists (a built-in or an earlier preset) and ``replace`` is False.
    """
    return PRESETS.register(name, fn, replace=replace, description=description)


_IMPORTED: dict[str, Any] = {}


def import_user_code(entries: list[str] | tuple[str, ...]) -> None:
    """Import user modules (names) or files (``*.py`` paths) once per process.

    This is how a sweep or the CLI sees rewards and presets registered by the user's own code
    (``imports = ["my_rewards.py"]`` in a spec, ``homing-jax --import my_rewards.py ...``)
    without editing the package. A file is executed once per process, so its
    ``register_*`` calls do not collide with themselves on a second sweep.
    """
    for entry in entries:
        if entry in _IMPORTED:
            continue
        if entry.endswith(".py"):
            path = os.path.abspath(entry)
            if not os.path.exists(path):
                raise ValueError(f"import: no such file {path}")
            name = f"homing_jax_user_{os.path.splitext(os.path.basename(path))[0]}"
            spec = importlib.util.spec_from_file_location(name, path)
            module = importlib.util.module_from_spec(spec)
            sys.modules[name] = module
            spec.loader.exec_module(module)
        else:
            module = importlib.import_module(entry)
        _IMPORTED[entry] = module


def get_preset(name: str) -> Preset:
    """The preset called ``name``.

    Raises:
        KeyError: unknown name; the message lists the known ones.
    """
    return Preset(name, PRESETS.get(name), PRESETS.describe_one(name))


def list_presets() -> dict[str, str]:
    """Registered preset names mapped to their descriptions."""
    return PRESETS.describe()


# ----------------------------------------------------------------------------- override keys


def _key_name(k: Any) -> str:
    for attr in ("name", "key", "idx"):
        if hasattr(k, attr):
            return str(getattr(k, attr))
    return str(k)


def hyper_leaves(hyper: Any) -> dict[str, Any]:
    """Dotted key -> leaf of a hyper pytree (``{"learner.lr": 0.001, ...}``)."""
    flat, _ = jax.tree_util.tree_flatten_with_path(hyper)
    return {".".join(_key_name(k) for k in path): leaf for path, leaf in flat}


def static_keys(preset: Preset, trainer: Trainer) -> tuple[set[str], bool]:
    """Known static keys, and whether the preset takes ``**kwargs`` (then any plain name).

    The known keys are the preset's named parameters plus, when it takes ``**kwargs``, the
    fields of ``trainer.static`` (a dataclass). Other plain names are passed on to a
    ``**kwargs`` preset, which is the judge: it raises on a bad one, before any compile.
    """
    params = inspect.signature(preset.fn).parameters.values()
    keys = {p.name for p in params if p.kind not in (p.VAR_KEYWORD, p.VAR_POSITIONAL)}
    var_kw = any(p.kind == p.VAR_KEYWORD for p in params)
    static = getattr(trainer, "config", None) or getattr(trainer, "static", None)
    if var_kw and getattr(trainer, "static_keys", None):
        keys |= set(trainer.static_keys)
    elif var_kw and dataclasses.is_dataclass(static):
        keys |= {f.name for f in dataclasses.fields(static)}
    return keys, var_kw


def split_overrides(
    overrides: Mapping[str, Any], preset: Preset, trainer: Trainer
) -> tuple[dict[str, Any], dict[str, Any]]:
    """Split dotted overrides into ``(static, hyper)`` for the built ``trainer``.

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
            raise KeyError(
                f"unknown override key '{key}' for preset '{preset.name}'; "
                f"hyper keys: {', '.join(sorted(hyper_known)) or '-'}; "
                f"static keys: {', '.join(sorted(static_known)) or '-'}"
            )
    return static, hyper


# ----------------------------------------------------------------------------- values


def _must_be_non_negative(key: str) -> bool:
    # Learning rates and epsilons (exploration, Adam) are never negative. Match whole
    # "_"-separated tokens so that e.g. "world_size" is not taken for a rate.
    for part in key.lower().replace("-", "_").split("."):
        tokens = part.split("_")
        if "lr" in tokens or any(t.startswith("eps") for t in tokens) or "learning" in tokens:
            return True
    return False


def check_static_value(key: str, value: Any) -> None:
    """Generic checks on a static override (rate-like keys must be >= 0)."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        return
    if isinstance(value, float) and not math.isfinite(value):
        raise ValueError(f"override '{key}' must be finite, got {value}")
    if _must_be_non_negative(key) and value < 0:
        raise ValueError(f"override '{key}' must be >= 0, got {value}")


def coerce_hyper_value(key: str, value: Any, default: Any) -> np.ndarray:
    """Check a hyper override against its default leaf and cast it to the leaf's dtype.

    Raises:
        ValueError: not numeric, not finite, wrong shape, fractional for an integer leaf, or
            negative for a rate-like key; the message names the key.
    """
    arr = np.asarray(value)
    if arr.dtype.kind not in "biuf":
        raise ValueError(f"override '{key}' must be numeric, got {value!r}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"override '{key}' must be finite, got {value!r}")
    if _must_be_non_negative(key) and np.any(arr < 0):
        raise ValueError(f"override '{key}' must be >= 0, got {value!r}")
    ref = np.asarray(jax.device_get(default))
    try:
        arr = np.broadcast_to(arr, ref.shape)
    except ValueError:
        raise ValueError(f"override '{key}' has shape {arr.shape}, expected {ref.shape}") from None
    if ref.dtype.kind in "iu" and np.any(arr != np.round(arr)):
        raise ValueError(f"override '{key}' must be an integer, got {value!r}")
    return arr.astype(ref.dtype)


def _set_path(node: Any, parts: list[str], value: Any) -> Any:
    if not parts:
        return value
    head, rest = parts[0], parts[1:]
    if dataclasses.is_dataclass(node):
        return dataclasses.replace(node, **{head: _set_path(getattr(node, head), rest, value)})
    if isinstance(node, Mapping):
        key = next(k for k in node if str(k) == head)
        return {**node, key: _set_path(node[key], rest, value)}
    if isinstance(node, tuple) and hasattr(node, "_replace"):
        return node._replace(**{head: _set_path(getattr(node, head), rest, value)})
    if isinstance(node, list | tuple):
        items = list(node)
        items[int(head)] = _set_path(items[int(head)], rest, value)
        return type(node)(items)
    raise TypeError(f"cannot set '{head}' inside {type(node).__name__}")


def apply_hyper(hyper: Any, overrides: Mapping[str, Any]) -> Any:
    """Return ``hyper`` with dotted ``overrides`` applied (checked and cast per leaf)."""
    leaves = hyper_leaves(hyper)
    for key, value in overrides.items():
        if key not in leaves:
            known = ", ".join(sorted(leaves))
            raise KeyError(f"unknown hyper key '{key}'; known: {known}")
        hyper = _set_path(hyper, key.split("."), coerce_hyper_value(key, value, leaves[key]))
    return hyper


def resolve(
    preset: str | Preset, overrides: Mapping[str, Any] | None = None
) -> tuple[Trainer, Any, dict[str, Any], dict[str, Any]]:
    """Build a preset with overrides: ``(trainer, hyper, static_overrides, hyper_overrides)``.

    Everything is checked here, before anything is compiled: unknown keys, value types and
    signs, then the trainer's own ``validate(hyper)`` hook when it has one.
    """
    preset = get_preset(preset) if isinstance(preset, str) else preset
    overrides = dict(overrides or {})
    trainer, preset_hyper = preset.build()
    static, hyper_ov = split_overrides(overrides, preset, trainer)
    for k, v in static.items():
        check_static_value(k, v)
    if static:
        trainer, preset_hyper = preset.build(**static)
    hyper = apply_hyper(apply_hyper(trainer.default_hyper(), preset_hyper), hyper_ov)
    validate = getattr(trainer, "validate", None)
    if callable(validate):
        validate(hyper)
    return trainer, hyper, static, hyper_ov
