"""Sweep specs: parse and validate the TOML form, expand its axes, group configs by static keys.

A sweep spec (TOML, or the same structure as a dict) names a preset, overrides and axes::

    name = "dqn-lr"                # run directory name (default: the file's stem)
    preset = "dqn_homing"
    seeds = 4                      # runs per config (>= 1); seed i uses fold_in(key(seed), i)
    seed = 0
    max_batch = 256                # runs per compiled call (memory bound); "auto" or absent
    vmap_width = 1                 # runs computed side by side within a call (default: all;
                                   # 1 on a CPU: vmapped convolutions run ~2x slower there)
    checkpoint_every = 1           # chunks between checkpoints (learner, envs, schedule)
    replay_checkpoint_every = 0    # chunks between replay checkpoints (0: never; a resume
                                   # then refills the replay, see launch/sweep.py)
    primary_metric = "success_rate"  # default: the trainer's primary_metric
    imports = ["my_rewards.py"]    # user code run first (.py relative to the spec, or modules)
    init_from = "../runs/room8"    # start every learner from a run dir's best model or a
                                   # model file (relative to the spec; launch/runs.py)
    tensorboard = false            # live TensorBoard event files (io/live.py)
    max_groups = 32                # refuse more static groups (compiles) than this

    [overrides]                    # dotted key = value, into static or hyper
    reward = "max_distance"
    "learner.gamma" = 0.99

    [axes.grid]                    # Cartesian product
    "learner.lr" = [1e-4, 3e-4]
    n_envs = [32, 64]              # a static key: one compile per value

    [[axes.cases]]                 # named settings (several keys at once), crossed with the
    case = "short horizon"         # grid; `case` is a label, not applied
    "learner.gamma" = 0.9
    "exploration.eps_end" = 0.1

    [axes.random]                  # `count` draws, crossed with the grid
    count = 8
    "learner.tau" = { log_uniform = [1e-3, 1e-1] }

Every key is classified against the preset's trainer by :mod:`homing_jax.launch.overrides`:
hyper leaves are traced, inert ones refused, static keys split configs into *groups*
(:func:`plan`), each of which
:mod:`homing_jax.launch.sweep` compiles once. Nothing here compiles: a bad spec or override
fails before any device work, with a :class:`~homing_jax.errors.UserError` (a ``ValueError``)
or a ``KeyError`` naming the file, key and what is expected. Static counts (``n_*``,
``*_every``, ``*_size``, ``*_per_chunk``, ``max_steps``) must be integers >= 1 and a static
key must keep its default's type (an int stays an int).
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from homing_jax import resources
from homing_jax.errors import UserError
from homing_jax.launch import presets
from homing_jax.launch.overrides import (
    check_static,
    import_user_code,
)

_SPEC_KEYS = {
    "name",
    "preset",
    "seeds",
    "seed",
    "max_batch",
    "vmap_width",
    "checkpoint_every",
    "primary_metric",
    "replay_checkpoint_every",
    "init_from",
    "tensorboard",
    "overrides",
    "axes",
    "imports",
    "max_groups",
}
MAX_GROUPS = 32
"""Default cap on a sweep's static groups: each is a compile of seconds to minutes."""
_DISTS = ("uniform", "log_uniform")


@dataclasses.dataclass
class SweepSpec:
    """A parsed sweep spec (see the module docstring for the TOML form)."""

    preset: str | presets.Preset
    name: str = "sweep"
    seeds: int = 1
    seed: int = 0
    max_batch: int | str | None = None
    vmap_width: int | None = None
    checkpoint_every: int = 1
    replay_checkpoint_every: int = 0
    primary_metric: str | None = None
    overrides: dict[str, Any] = dataclasses.field(default_factory=dict)
    grid: dict[str, list[Any]] = dataclasses.field(default_factory=dict)
    cases: list[dict[str, Any]] = dataclasses.field(default_factory=list)
    random: dict[str, tuple[str, float, float]] = dataclasses.field(default_factory=dict)
    random_count: int = 0
    imports: list[str] = dataclasses.field(default_factory=list)
    max_groups: int = MAX_GROUPS
    init_from: str | None = None
    tensorboard: bool = False

    def to_dict(self) -> dict[str, Any]:
        """The resolved spec in its TOML structure (written as ``spec.toml``)."""
        d: dict[str, Any] = {
            "name": self.name,
            "preset": self.preset if isinstance(self.preset, str) else self.preset.name,
            "seeds": self.seeds,
            "seed": self.seed,
            "checkpoint_every": self.checkpoint_every,
        }
        if self.replay_checkpoint_every:
            d["replay_checkpoint_every"] = self.replay_checkpoint_every
        if self.imports:
            d["imports"] = list(self.imports)
        if self.init_from:
            d["init_from"] = self.init_from
        if self.tensorboard:
            d["tensorboard"] = True
        if self.max_batch is not None:
            d["max_batch"] = self.max_batch
        if self.vmap_width is not None:
            d["vmap_width"] = self.vmap_width
        if self.primary_metric:
            d["primary_metric"] = self.primary_metric
        if self.max_groups != MAX_GROUPS:
            d["max_groups"] = self.max_groups
        d["overrides"] = dict(self.overrides)
        rnd: dict[str, Any] = {k: {dist: [lo, hi]} for k, (dist, lo, hi) in self.random.items()}
        if rnd:
            rnd = {"count": self.random_count, **rnd}
        d["axes"] = {"grid": dict(self.grid), "random": rnd}
        if self.cases:
            d["axes"]["cases"] = [dict(c) for c in self.cases]
        return d


def _count(d: Mapping[str, Any], key: str) -> int:
    """An optional integer >= 0 of the spec (0 when absent)."""
    v = d.get(key, 0)
    if isinstance(v, bool) or not isinstance(v, int) or v < 0:
        raise UserError(f"spec '{key}' must be an integer >= 0, got {v!r}")
    return v


def _flatten(table: Mapping[str, Any], stop, prefix: str = "") -> dict[str, Any]:
    # TOML dotted keys (learner.lr = 1) arrive as nested tables: flatten back to "learner.lr".
    out = {}
    for k, v in table.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping) and not stop(v):
            out.update(_flatten(v, stop, key + "."))
        else:
            out[key] = v
    return out


def _positive_int(d: Mapping[str, Any], key: str, default: int, minimum: int = 1) -> int:
    v = d.get(key, default)
    if isinstance(v, bool) or not isinstance(v, int) or v < minimum:
        raise ValueError(f"spec '{key}' must be an integer >= {minimum}, got {v!r}")
    return v


def _table(d: Mapping[str, Any], key: str, what: str) -> dict[str, Any]:
    """``d[key]`` (absent: empty), which must be a TOML table."""
    v = d.get(key, {})
    if not isinstance(v, Mapping):
        raise UserError(f"spec '{what}' must be a table ([{what}]), got {v!r}")
    return dict(v)


def _parse_random(table: Mapping[str, Any]) -> tuple[dict[str, tuple[str, float, float]], int]:
    table = dict(table)
    count = _positive_int(table, "count", 1) if table else 0
    table.pop("count", None)
    if count and not table:
        # else `count` draws of nothing would silently run the grid once
        raise UserError(
            f"[axes.random] has count = {count} but no keys; add keys such as "
            "'\"learner.lr\" = {log_uniform = [1e-4, 1e-2]}' or remove count"
        )
    axes = {}
    for key, v in _flatten(table, lambda t: any(d in t for d in _DISTS)).items():
        if not isinstance(v, Mapping) or len(v) != 1 or next(iter(v)) not in _DISTS:
            raise ValueError(f"random axis '{key}' must be {{uniform = [lo, hi]}} or log_uniform")
        dist, rng = next(iter(v.items()))
        numbers = isinstance(rng, list) and all(
            isinstance(x, int | float) and not isinstance(x, bool) for x in rng
        )
        if not numbers or len(rng) != 2:
            raise ValueError(f"random axis '{key}': range must be [lo, hi], got {rng!r}")
        lo, hi = float(rng[0]), float(rng[1])
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise ValueError(f"random axis '{key}': need finite lo < hi, got {rng!r}")
        if dist == "log_uniform" and lo <= 0:
            raise ValueError(f"random axis '{key}': log_uniform needs lo > 0, got {lo}")
        axes[key] = (dist, lo, hi)
    return axes, count


def parse_spec(
    spec: Mapping[str, Any] | str | Path | SweepSpec, name: str | None = None
) -> SweepSpec:
    """Parse a spec from a TOML file path, a dict of the same structure, or pass a SweepSpec.

    Raises:
        UserError: a missing or malformed file, unknown top-level keys, seeds < 1, malformed
            axes (a ``ValueError``; the message names the file or key).
    """
    if isinstance(spec, SweepSpec):
        return spec
    base = Path.cwd()
    if isinstance(spec, str | Path):
        path = resources.spec_file(spec)  # a file, else a packaged spec's name
        d = _load_toml(path)
        name, base = name or path.stem, path.resolve().parent
    else:
        d = dict(spec)
    imports = d.get("imports", [])
    if not isinstance(imports, list) or not all(isinstance(i, str) for i in imports):
        raise ValueError(f"spec 'imports' must be a list of module names or .py paths: {imports!r}")
    # .py paths are relative to the spec file; stored absolute so resume/eval work from anywhere.
    imports = [str((base / i).resolve()) if i.endswith(".py") else i for i in imports]
    unknown = set(d) - _SPEC_KEYS
    if unknown:
        raise ValueError(f"unknown spec keys {sorted(unknown)}; known: {sorted(_SPEC_KEYS)}")
    if "preset" not in d:
        raise ValueError("spec needs a 'preset' (a preset name: homing-jax list)")
    if not isinstance(d["preset"], str | presets.Preset) and isinstance(
        d["preset"], int | float | list | Mapping
    ):
        raise UserError(f"spec 'preset' must be a preset name, got {d['preset']!r}")
    axes = _table(d, "axes", "axes")
    kinds = {"grid", "random", "cases"}
    if set(axes) - kinds:
        raise UserError(f"unknown axes kinds {sorted(set(axes) - kinds)}; known: {sorted(kinds)}")
    cases = axes.get("cases", [])
    if not isinstance(cases, list) or not all(isinstance(c, Mapping) and c for c in cases):
        raise UserError("spec 'axes.cases' must be a list of non-empty tables ([[axes.cases]])")
    if "cases" in axes and not cases:  # else the base config would run alone, silently
        raise UserError(
            "spec 'axes.cases' is an empty list: give at least one [[axes.cases]] table, "
            "or remove 'cases'"
        )
    cases = [_flatten(c, lambda t: False) for c in cases]
    grid = _flatten(_table(axes, "grid", "axes.grid"), lambda t: False)
    for k, v in grid.items():
        if not isinstance(v, list) or not v:
            raise ValueError(f"grid axis '{k}' must be a non-empty list, got {v!r}")
    rnd, count = _parse_random(_table(axes, "random", "axes.random"))
    if set(grid) & set(rnd):
        raise ValueError(f"keys on both grid and random axes: {sorted(set(grid) & set(rnd))}")
    max_batch = d.get("max_batch")
    if max_batch is not None and max_batch != "auto":
        max_batch = _positive_int(d, "max_batch", 1)
    for key in ("name", "primary_metric"):
        if d.get(key) is not None and not isinstance(d[key], str):
            raise UserError(f"spec '{key}' must be a string, got {d[key]!r}")
    init_from = d.get("init_from")
    if init_from is not None:
        if not isinstance(init_from, str) or not init_from:
            raise UserError(f"spec 'init_from' must be a path, got {init_from!r}")
        init_from = str((base / init_from).resolve()) if base else init_from
        if not Path(init_from).exists():
            raise UserError(f"spec 'init_from': {init_from} does not exist")
    overrides = _table(d, "overrides", "overrides")
    tensorboard = d.get("tensorboard", False)
    if not isinstance(tensorboard, bool):
        raise UserError(f"spec 'tensorboard' must be true or false, got {tensorboard!r}")
    return SweepSpec(
        preset=d["preset"],
        name=str(d.get("name") or name or "sweep"),
        seeds=_positive_int(d, "seeds", 1),
        seed=_positive_int(d, "seed", 0, minimum=0),
        max_batch=max_batch,
        vmap_width=None if d.get("vmap_width") is None else _positive_int(d, "vmap_width", 1),
        checkpoint_every=_positive_int(d, "checkpoint_every", 1),
        replay_checkpoint_every=_count(d, "replay_checkpoint_every"),
        primary_metric=d.get("primary_metric"),
        overrides=_flatten(overrides, lambda t: False),
        grid=grid,
        cases=cases,
        random=rnd,
        random_count=count,
        imports=imports,
        max_groups=_positive_int(d, "max_groups", MAX_GROUPS),
        init_from=init_from,
        tensorboard=tensorboard,
    )


def _load_toml(path: Path) -> dict[str, Any]:
    if not path.exists():
        raise UserError(f"spec file {path} not found (expected a TOML sweep spec)")
    if not path.is_file():
        raise UserError(f"spec {path} is not a file (expected a TOML sweep spec)")
    try:
        # "utf-8-sig": a byte-order mark (as some editors save UTF-8) is not part of the TOML
        return tomllib.loads(path.read_bytes().decode("utf-8-sig"))
    except tomllib.TOMLDecodeError as e:
        raise UserError(f"spec file {path} is not valid TOML: {e}") from None
    except UnicodeDecodeError:
        raise UserError(f"spec file {path} is not text (expected a TOML sweep spec)") from None


__all__ = ["MAX_GROUPS", "SweepSpec", "check_static", "import_user_code", "parse_spec"]
