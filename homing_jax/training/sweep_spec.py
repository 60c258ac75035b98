"""Sweep specs: parse and validate the TOML form, expand its axes, group configs by static keys.

A sweep spec (TOML, or the same structure as a dict) names a preset, overrides and axes::

    name = "dqn-lr"                # run directory name (default: the file's stem)
    preset = "dqn_homing"
    seeds = 4                      # runs per config (>= 1); seed i uses fold_in(key(seed), i)
    seed = 0
    max_batch = 256                # runs per compiled call (memory bound); "auto" or absent
    checkpoint_every = 1           # chunks between full-carry checkpoints
    primary_metric = "eval/score"  # default: trainer.primary_metric, else "eval/score"
    imports = ["my_rewards.py"]    # user code run first (registers rewards, presets); .py
                                   # paths relative to the spec file, or module names

    [overrides]                    # dotted key = value, into static or hyper
    reward = "max_distance"
    "dqn.gamma" = 0.99

    [axes.grid]                    # Cartesian product
    "dqn.lr" = [1e-4, 3e-4]
    n_envs = [32, 64]              # a static key: one compile per value

    [axes.random]                  # `count` draws, crossed with the grid
    count = 8
    "exploration.eps_end" = { uniform = [0.01, 0.1] }
    "dqn.tau" = { log_uniform = [1e-3, 1e-1] }

Every key is classified against the preset's trainer (see :mod:`homing_jax.training.presets`):
hyper leaves are traced, static keys split configs into *groups* (:func:`plan`), each of which
:mod:`homing_jax.training.sweep` compiles once. Nothing here compiles: a bad spec or override
fails before any device work.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import math
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from homing_jax.training import presets
from homing_jax.training.loop import Trainer

_SPEC_KEYS = {
    "name", "preset", "seeds", "seed", "max_batch", "checkpoint_every", "primary_metric",
    "overrides", "axes", "imports",
}  # fmt: skip
_DISTS = ("uniform", "log_uniform")
# In-process cache, so that repeated sweeps (notebooks, resume, tests) do not rebuild
# trainers: (preset fn, static overrides) -> built trainer. Small and FIFO: trainers can hold
# big constants. ``sweep`` keeps its compiled programs in caches of the same kind.
_CACHE_SIZE = 16
_TRAINERS: dict[tuple[Any, str], tuple[Trainer, dict[str, Any]]] = {}


def _cached(cache: dict, key: Any, make) -> Any:
    if key not in cache:
        if len(cache) >= _CACHE_SIZE:
            cache.pop(next(iter(cache)))
        cache[key] = make()
    return cache[key]


@dataclasses.dataclass
class SweepSpec:
    """A parsed sweep spec (see the module docstring for the TOML form)."""

    preset: str | presets.Preset
    name: str = "sweep"
    seeds: int = 1
    seed: int = 0
    max_batch: int | str | None = None
    checkpoint_every: int = 1
    primary_metric: str | None = None
    overrides: dict[str, Any] = dataclasses.field(default_factory=dict)
    grid: dict[str, list[Any]] = dataclasses.field(default_factory=dict)
    random: dict[str, tuple[str, float, float]] = dataclasses.field(default_factory=dict)
    random_count: int = 0
    imports: list[str] = dataclasses.field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        """The resolved spec in its TOML structure (written as ``spec.toml``)."""
        d: dict[str, Any] = {
            "name": self.name,
            "preset": self.preset if isinstance(self.preset, str) else self.preset.name,
            "seeds": self.seeds,
            "seed": self.seed,
            "checkpoint_every": self.checkpoint_every,
        }
        if self.imports:
            d["imports"] = list(self.imports)
        if self.max_batch is not None:
            d["max_batch"] = self.max_batch
        if self.primary_metric:
            d["primary_metric"] = self.primary_metric
        d["overrides"] = dict(self.overrides)
        rnd: dict[str, Any] = {k: {dist: [lo, hi]} for k, (dist, lo, hi) in self.random.items()}
        if rnd:
            rnd = {"count": self.random_count, **rnd}
        d["axes"] = {"grid": dict(self.grid), "random": rnd}
        return d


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


def _parse_random(table: Mapping[str, Any]) -> tuple[dict[str, tuple[str, float, float]], int]:
    table = dict(table)
    count = _positive_int(table, "count", 1) if table else 0
    table.pop("count", None)
    axes = {}
    for key, v in _flatten(table, lambda t: any(d in t for d in _DISTS)).items():
        if not isinstance(v, Mapping) or len(v) != 1 or next(iter(v)) not in _DISTS:
            raise ValueError(f"random axis '{key}' must be {{uniform = [lo, hi]}} or log_uniform")
        dist, rng = next(iter(v.items()))
        if len(rng) != 2 or not all(isinstance(x, int | float) for x in rng):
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
        ValueError: unknown top-level keys, seeds < 1, malformed axes.
    """
    if isinstance(spec, SweepSpec):
        return spec
    base = Path.cwd()
    if isinstance(spec, str | Path):
        path = Path(spec)
        with open(path, "rb") as f:
            d = tomllib.load(f)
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
        raise ValueError("spec needs a 'preset'")
    axes = dict(d.get("axes", {}))
    if set(axes) - {"grid", "random"}:
        raise ValueError(f"unknown axes kinds {sorted(set(axes) - {'grid', 'random'})}")
    grid = _flatten(axes.get("grid", {}), lambda t: False)
    for k, v in grid.items():
        if not isinstance(v, list) or not v:
            raise ValueError(f"grid axis '{k}' must be a non-empty list, got {v!r}")
    rnd, count = _parse_random(axes.get("random", {}))
    if set(grid) & set(rnd):
        raise ValueError(f"keys on both grid and random axes: {sorted(set(grid) & set(rnd))}")
    max_batch = d.get("max_batch")
    if max_batch is not None and max_batch != "auto":
        max_batch = _positive_int(d, "max_batch", 1)
    return SweepSpec(
        preset=d["preset"],
        name=str(d.get("name") or name or "sweep"),
        seeds=_positive_int(d, "seeds", 1),
        seed=_positive_int(d, "seed", 0, minimum=0),
        max_batch=max_batch,
        checkpoint_every=_positive_int(d, "checkpoint_every", 1),
        primary_metric=d.get("primary_metric"),
        overrides=_flatten(d.get("overrides", {}), lambda t: False),
        grid=grid,
        random=rnd,
        random_count=count,
        imports=imports,
    )


def expand(spec: SweepSpec) -> list[dict[str, Any]]:
    """All configs of a spec: overrides + (grid product x random draws), in a fixed order."""
    rng = np.random.default_rng(spec.seed)
    draws = []
    for _ in range(spec.random_count if spec.random else 1):
        draw = {}
        for key, (dist, lo, hi) in spec.random.items():
            u = rng.uniform(0.0, 1.0)
            draw[key] = (
                lo + u * (hi - lo)
                if dist == "uniform"
                else math.exp(math.log(lo) + u * (math.log(hi) - math.log(lo)))
            )
        draws.append(draw)
    keys = list(spec.grid)
    configs = []
    for values in itertools.product(*(spec.grid[k] for k in keys)):
        for draw in draws:
            configs.append({**spec.overrides, **dict(zip(keys, values, strict=True)), **draw})
    return configs


@dataclasses.dataclass
class Group:
    """Configs sharing one static config, hence one compiled program."""

    index: int
    static: dict[str, Any]
    trainer: Trainer
    config_ids: list[int]
    hypers: list[Any]
    preset_hyper: dict[str, Any] = dataclasses.field(default_factory=dict)


def _resolve_preset(p: str | presets.Preset | Trainer) -> presets.Preset:
    if isinstance(p, str):
        return presets.get_preset(p)
    if isinstance(p, presets.Preset):
        return p
    # A trainer object (Python API): wrap it; it has no static keys to vary.
    return presets.Preset(getattr(p, "name", "trainer"), lambda: p)


def plan(spec: SweepSpec) -> tuple[list[Group], list[dict[str, Any]]]:
    """Validate every config and group them by static overrides; nothing is compiled.

    Returns:
        ``(groups, config_records)``; a record holds the config's overrides and resolved hyper.
    """
    presets.import_user_code(spec.imports)  # user rewards/presets register themselves
    preset = _resolve_preset(spec.preset)
    base_trainer, _ = _cached(_TRAINERS, (preset.fn, json.dumps({})), preset.build)
    groups: dict[str, Group] = {}
    records = []
    for cid, overrides in enumerate(expand(spec)):
        try:
            static, hyper_ov = presets.split_overrides(overrides, preset, base_trainer)
            gkey = json.dumps(static, sort_keys=True, default=str)
            if gkey not in groups:
                for k, v in static.items():
                    presets.check_static_value(k, v)
                trainer, preset_hyper = _cached(
                    _TRAINERS, (preset.fn, gkey), lambda static=static: preset.build(**static)
                )
                groups[gkey] = Group(len(groups), static, trainer, [], [], preset_hyper)
            g = groups[gkey]
            hyper = presets.apply_hyper(g.trainer.default_hyper(), g.preset_hyper)
            hyper = presets.apply_hyper(hyper, hyper_ov)
            if callable(getattr(g.trainer, "validate", None)):
                g.trainer.validate(hyper)
        except (KeyError, ValueError) as e:
            msg = e.args[0] if e.args else str(e)
            raise type(e)(f"config {cid} {overrides}: {msg}") from e
        g.config_ids.append(cid)
        g.hypers.append(hyper)
        leaves = {k: np.asarray(v).tolist() for k, v in presets.hyper_leaves(hyper).items()}
        records.append(
            {"config_id": cid, "group": g.index, "overrides": overrides, "static": static,
             "hyper": leaves}
        )  # fmt: skip
    return list(groups.values()), records


__all__ = ["Group", "SweepSpec", "expand", "parse_spec", "plan"]
