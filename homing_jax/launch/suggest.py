"""Did-you-mean for an unknown override key: the known keys it most likely meant."""

from __future__ import annotations

import dataclasses
import difflib
from collections.abc import Iterable, Mapping
from typing import Any

from homing_jax.engine.trainer_types import program_parts


def table_keys(static_known: set[str], trainer: Any) -> set[str]:
    """The entries of the static tables among ``static_known`` (the generic preset's
    ``train``, ``learner``, ``task``): ``train.n_envs``, ``learner.network``, ..."""
    pp = program_parts(trainer)
    statics = {
        "train": pp.static,
        "learner": getattr(pp.learner, "static", None),
        "task": getattr(pp.task, "static", None),
    }
    out = set()
    for head, static in statics.items():
        if head in static_known and dataclasses.is_dataclass(static):
            out |= {f"{head}.{f.name}" for f in dataclasses.fields(static)}
    return out


def did_you_mean(key: str, known: Iterable[str]) -> str:
    """``"; did you mean 'train.n_envs'?"`` for a mistyped or misplaced ``key`` (the known keys
    with the same last part, then the closest by :mod:`difflib`), else ``""``."""
    known = sorted(set(known) - {key})
    last = {k: k.rsplit(".", 1)[-1] for k in known}
    leaf = key.rsplit(".", 1)[-1]
    near_leaves = difflib.get_close_matches(leaf, sorted(set(last.values())), n=3, cutoff=0.75)
    by_leaf = [k for lf in [leaf, *near_leaves] for k in known if last[k] == lf]
    near = difflib.get_close_matches(key, known, n=3, cutoff=0.8)
    picks = list(dict.fromkeys(by_leaf + near))[:3]
    return f"; did you mean {' or '.join(map(repr, picks))}?" if picks else ""


def table_entry(name: str, static: Mapping[str, Any]) -> str | None:
    """``"train.n_env"`` where ``name`` is an entry of one of the tables in ``static`` (the
    static overrides of one build), else None."""
    tables = [h for h, v in static.items() if isinstance(v, Mapping) and name in v]
    return f"{tables[0]}.{name}" if tables else None
