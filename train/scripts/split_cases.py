"""Split a sweep spec's ``[[axes.cases]]`` into one spec per case, to run side by side.

One-robot runs are latency-bound on a GPU: a process per static group, run at once (under
MPS where there is one), keeps the card busy where one process would run the groups one after
another. Each written spec is the original with a single case, named ``<name>@<case>`` (the
``<spec>@<value>`` directories that ``train/scripts/report_runs.py`` and
``train/scripts/ablation_table.py`` read as one comparison). Prints the written paths, one per
line.

    python train/scripts/split_cases.py train/dqn_report_ablation.toml train/.gpu [key=value ...]

``key=value`` pairs (TOML values, e.g. ``seeds=8``) replace top-level spec fields.
"""

from __future__ import annotations

import argparse
import re
import sys
import tomllib
from pathlib import Path

import tomli_w

SAFE = re.compile(r"[^A-Za-z0-9._+-]")


def split(spec_path: Path, out_dir: Path, top: dict) -> list[Path]:
    """Write one spec per case of ``spec_path`` into ``out_dir``; returns the paths."""
    spec = tomllib.loads(spec_path.read_text())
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
        # imports are relative to the spec file: keep them pointing at the same files
        if "imports" in one:
            base = spec_path.resolve().parent
            one["imports"] = [str((base / p).resolve()) for p in one["imports"]]
        path = out_dir / f"{one['name']}.toml"
        path.write_text(tomli_w.dumps(one))
        paths.append(path)
    return paths


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("spec", type=Path)
    ap.add_argument("out_dir", type=Path)
    ap.add_argument("fields", nargs="*", help="top-level key=value (TOML values)")
    a = ap.parse_args(argv)
    top = {}
    for kv in a.fields:
        k, _, v = kv.partition("=")
        top[k] = tomllib.loads(f"v = {v}")["v"]
    for p in split(a.spec, a.out_dir, top):
        print(p)


if __name__ == "__main__":
    sys.exit(main())
