"""Named experiment presets and the resolution of ``key=value`` overrides.

A *preset* is a function of keyword arguments (the static config: shapes, names, program
choices such as ``reward="max_distance"`` or ``n_envs=64``) returning a :class:`Trainer`, or
``(trainer, hyper_overrides)`` where ``hyper_overrides`` maps dotted hyper keys to values::

    from homing_jax.launch.presets import register_preset

    @register_preset("my_dqn", description="DQN homing, my defaults")
    def my_dqn(reward: str = "max_distance", n_envs: int = 64, **static):
        return build_dqn_homing(reward=reward, n_envs=n_envs, **static), {}

The built-in presets (``experiments/homing/presets.py``, ``experiments/facing/presets.py``) are
entries of :data:`PRESETS` from the start, imported on first lookup; a name taken by a built-in or
an earlier registration is refused unless ``replace=True``. Third-party code calls
:func:`register_preset` (directly or in a file named by ``imports``) before running a sweep.

Override keys are classified against the built trainer by :mod:`homing_jax.launch.overrides`
(the one module that does it).
"""

from __future__ import annotations

import dataclasses
import importlib
import importlib.util
import os
import sys
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from homing_jax.registry import Registry

if TYPE_CHECKING:  # not imported at run time: `homing-jax list` starts no JAX
    from homing_jax.engine.loop import Trainer

PresetFn = Callable[..., Any]

_SETTINGS = (
    "3a_eps0.05",
    "3a_eps0.1",
    "5a_eps0.05",
    "5a_eps0.1",
    "dev_nb5000_eps0.1to0.01",
    "dev_nb5000_eps0.1",
    "dev_nb10000_eps0.1",
    "dev_nb15000_eps0.1",
)
_BUILTINS = {
    "generic": "homing_jax.launch.generic_preset:generic",
    "dqn_homing": "homing_jax.experiments.homing.presets:generic",
    "dqn_room8_table1": "homing_jax.experiments.homing.presets:table1",
    "dqn_partitions_table2": "homing_jax.experiments.homing.presets:table2",
    "dqn_batch_size": "homing_jax.experiments.homing.presets:batch_table",
    "dqn_fast": "homing_jax.experiments.homing.presets:fast",
    "facing": "homing_jax.experiments.facing.presets:facing",
    "dqn_facing": "homing_jax.experiments.facing.presets:dqn_facing",
    "facing_perceptual_growth": "homing_jax.experiments.facing.presets:facing_perceptual_growth",
    "facing_tuned": "homing_jax.experiments.facing.presets:facing_tuned",
    **{
        f"facing_{s}": "homing_jax.experiments.facing.presets:facing_" + s.replace(".", "_")
        for s in _SETTINGS
    },
}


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


BUILTIN_PRESETS = tuple(_BUILTINS)
"""The names of the package's own presets."""

# the setting presets are generated functions: their docstring is no literal of the source
_DESCRIPTIONS = {f"facing_{s}": f"DSOM-Q facing, paper setting {s}." for s in _SETTINGS}

PRESETS = Registry("preset", _BUILTINS, _DESCRIPTIONS)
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


def list_presets(load: bool = True) -> dict[str, str]:
    """Registered preset names mapped to their descriptions (``load=False``: read from the
    built-ins' sources, importing none of them; see :meth:`Registry.describe`)."""
    return PRESETS.describe(load=load)
