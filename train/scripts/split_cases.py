"""Split a sweep spec's ``[[axes.cases]]`` (or one grid axis) into one spec per value.

One-robot runs are latency-bound on a GPU: a process per static group, run at once (under
MPS where there is one), keeps the card busy where one process would run the groups one after
another. Each written spec is the original with a single case, named ``<name>@<case>`` (the
``<spec>@<value>`` directories that ``train/scripts/report_runs.py`` and
``train/scripts/ablation_table.py`` read as one comparison). Prints the written paths, one per
line.

    python train/scripts/split_cases.py train/dqn_report_ablation.toml train/.gpu [key=value ...]
    python train/scripts/split_cases.py train/dqn_reward_systems.toml train/.gpu --axis reward

With ``--axis KEY`` the values of the grid axis ``KEY`` are split instead (one spec per value,
named ``<name>@<value>``; the spec's other axes stay).

``key=value`` pairs (TOML values, e.g. ``seeds=8``) replace top-level spec fields; ``key=``
removes one (e.g. ``vmap_width=``, a CPU spec's one-run-at-a-time setting, on a GPU).
"""

from __future__ import annotations

import argparse
import re
import sys
import tomllib
from pathlib import Path

import tomli_w

SAFE = re.compile(r"[^A-Za-z0-9._+-]")


def split(
    spec_path: Path, out_dir: Path, top: dict, axis: str | None = None, drop: tuple = ()
) -> list[Path]:
    """Write one spec per case (or per value of grid ``axis``) of ``spec_path`` into
    ``out_dir``, with the top-level fields ``top`` set and ``drop`` removed; returns the
    paths."""
    spec = {k: v for k, v in tomllib.loads(spec_path.read_text()).items() if k not in drop}
    if axis is not None:
        return _split_axis(spec, spec_path, out_dir, top, axis)
    cases = spec.get("axes", {}).get("cases", [])
    if not cases:
        raise SystemExit(f"{spec_path}: no [[axes.cases]] to split")
    names = [str(c.get("case", i)) for i, c in enumerate(cases)]
    if len(set(names)) != len(names):
        raise SystemExit(f"{spec_path}: case names repeat: {names}")
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, case in zip(names, cases, strict=True):
        one = {**spec, **top, "name": f"{spec['name']}@{SAFE.sub('_', name)}"}
        one["axes"] = {**spec["axes"], "cases": [case]}
        paths.append(_write(one, spec_path, out_dir))
    return paths


def _split_axis(spec: dict, spec_path: Path, out_dir: Path, top: dict, axis: str) -> list[Path]:
    grid = spec.get("axes", {}).get("grid", {})
    if axis not in grid:
        raise SystemExit(f"{spec_path}: no grid axis {axis!r} (grid: {sorted(grid)})")
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for value in grid[axis]:
        one = {**spec, **top, "name": f"{spec['name']}@{SAFE.sub('_', str(value).lower())}"}
        one["axes"] = {**spec["axes"], "grid": {**grid, axis: [value]}}
        paths.append(_write(one, spec_path, out_dir))
    return paths


def _write(one: dict, spec_path: Path, out_dir: Path) -> Path:
    # paths in a spec are relative to its file: keep them pointing at the same files
    base = spec_path.resolve().parent
    if "imports" in one:
        one["imports"] = [str((base / p).resolve()) for p in one["imports"]]
    if "init_from" in one:
        one["init_from"] = str((base / one["init_from"]).resolve())
    path = out_dir / f"{one['name']}.toml"
    path.write_text(tomli_w.dumps(one))
    return path


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("spec", type=Path)
    ap.add_argument("out_dir", type=Path)
    ap.add_argument("fields", nargs="*", help="top-level key=value (TOML values)")
    ap.add_argument("--axis", help="split this grid axis instead of the cases")
    a = ap.parse_intermixed_args(argv)
    top, drop = {}, []
    for kv in a.fields:
        k, _, v = kv.partition("=")
        if v.strip():
            top[k] = tomllib.loads(f"v = {v}")["v"]
        else:
            drop.append(k)
    for p in split(a.spec, a.out_dir, top, a.axis, tuple(drop)):
        print(p)


if __name__ == "__main__":
    sys.exit(main())
