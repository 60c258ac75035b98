"""A parsed sweep spec's plan: its configs expanded, grouped by their static settings (one
compile each), each group's trainer built once (:func:`expand`, :func:`count_groups`,
:func:`plan`). Parsing and checking the TOML form is :mod:`~homing_jax.launch.sweep_spec`'s.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import math
from typing import Any

import numpy as np

from homing_jax.engine.loop import Trainer, hyper_leaves
from homing_jax.engine.trainer_types import preset_info
from homing_jax.errors import UserError
from homing_jax.launch.acting import check_acting
from homing_jax.launch.overrides import (
    apply_hyper,
    check_trainer,
    classify,
    import_user_code,
    resolve_preset,
    settle,
)
from homing_jax.launch.sweep_spec import SweepSpec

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


def expand(spec: SweepSpec) -> list[dict[str, Any]]:
    """All configs of a spec: overrides + (cases x grid product x random draws), in a fixed
    order. A case's ``case`` key is a label: it is kept in the config record, not applied."""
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
    for case in spec.cases or [{}]:
        for values in itertools.product(*(spec.grid[k] for k in keys)):
            for draw in draws:
                grid = dict(zip(keys, values, strict=True))
                configs.append({**spec.overrides, **case, **grid, **draw})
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


def count_groups(spec: SweepSpec) -> int:
    """The number of static groups (compiles) of ``spec``, without building any trainer."""
    import_user_code(spec.imports, "spec imports")
    preset = resolve_preset(spec.preset)
    base_trainer, _ = _cached(_TRAINERS, (preset.fn, json.dumps({})), preset.build)
    return len(classify(expand(spec), preset, base_trainer)[1])


def plan(spec: SweepSpec) -> tuple[list[Group], list[dict[str, Any]]]:
    """Validate every config and group them by static overrides; nothing is compiled.

    Returns:
        ``(groups, config_records)``; a record holds the config's overrides and resolved hyper.

    Raises:
        UserError, KeyError, ValueError: a bad key or value, failing user code, or more
            groups than ``spec.max_groups`` (checked before any group's trainer is built).
    """
    import_user_code(spec.imports, "spec imports")  # user rewards/presets register themselves
    preset = resolve_preset(spec.preset)
    base_trainer, _ = _cached(_TRAINERS, (preset.fn, json.dumps({})), preset.build)
    items, keys = classify(expand(spec), preset, base_trainer)
    if len(keys) > spec.max_groups:
        raise UserError(
            f"the spec makes {len(keys)} static groups, one compile each (often minutes), more "
            f"than max_groups = {spec.max_groups}; rerun with --yes (or set max_groups in the "
            "spec) to run them all"
        )
    groups: dict[str, Group] = {}
    records = []
    axes = {*spec.grid, *spec.random}

    def build(static):
        gkey = json.dumps(static, sort_keys=True, default=str)
        return _cached(_TRAINERS, (preset.fn, gkey), lambda: preset.build(**static))[0]

    for cid, overrides, static, hyper_ov, gkey in items:
        try:
            static, hyper_ov = settle(overrides, preset, static, build)  # keys of its trainer
            gkey = json.dumps(static, sort_keys=True, default=str)
            if gkey not in groups:
                trainer, preset_hyper = _TRAINERS[(preset.fn, gkey)]  # built by settle
                check_trainer(trainer, preset, static)
                groups[gkey] = Group(len(groups), static, trainer, [], [], preset_hyper)
            g = groups[gkey]
            hyper = apply_hyper(g.trainer.default_hyper(), g.preset_hyper)
            hyper = apply_hyper(hyper, hyper_ov)
            check_acting(g.trainer, hyper, hyper_ov, axes)  # every overridden key must act
            if (validate := preset_info(g.trainer).validate) is not None:
                validate(hyper)
        except (KeyError, ValueError) as e:
            msg = e.args[0] if e.args else str(e)
            raise type(e)(f"{msg} (config {cid}: {str(overrides)[:200]})") from e
        g.config_ids.append(cid)
        g.hypers.append(hyper)
        leaves = {k: np.asarray(v).tolist() for k, v in hyper_leaves(hyper).items()}
        records.append(
            {
                "config_id": cid,
                "group": g.index,
                "overrides": overrides,
                "static": static,
                "hyper": leaves,
            }
        )
    return list(groups.values()), records


__all__ = ["Group", "count_groups", "expand", "plan"]
