"""Where the test suite's time goes: per test and per file, trace / lower / compile seconds; JSON.

Reads the folder a suite run wrote with ``HOMING_JAX_SUITE_PROFILE=<folder>`` set (``tests/
conftest.py``: one JSON line per test and worker, with its wall seconds, the seconds JAX spent
tracing, lowering to MLIR and compiling with XLA in that worker, its compiles and persistent-cache
hits and misses). Child processes' compiles are not seen: only their wall time, inside the test
that started them.

    HOMING_JAX_SUITE_PROFILE=runs/suite_profile .venv/bin/python -m pytest
    python benchmarks/suite_profile.py runs/suite_profile [--top 30]
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict
from pathlib import Path

FIELDS = ("wall_s", "trace_s", "lower_s", "compile_s", "compiles", "cache_hits", "cache_misses")


def load(folder: Path) -> list[dict]:
    """Every test row of every worker's file in ``folder``."""
    rows = []
    for path in sorted(folder.glob("*.jsonl")):
        for line in path.read_text().splitlines():
            rows.append({"worker": path.stem, **json.loads(line)})
    if not rows:
        raise SystemExit(f"no *.jsonl rows in {folder}: run the suite with "
                         "HOMING_JAX_SUITE_PROFILE set to it first")  # fmt: skip
    return rows


def summarise(rows: list[dict], top: int) -> dict:
    """Totals, the ``top`` tests by wall time and every file's sums."""
    total = {f: round(sum(r.get(f, 0) for r in rows), 1) for f in FIELDS}
    files: dict[str, dict] = defaultdict(lambda: dict.fromkeys(FIELDS, 0.0))
    for r in rows:
        f = files[r["test"].split("::")[0]]
        for k in FIELDS:
            f[k] += r.get(k, 0)
    by_file = sorted(files.items(), key=lambda kv: -kv[1]["wall_s"])
    tests = sorted(rows, key=lambda r: -r["wall_s"])[:top]

    def rnd(d: dict) -> dict:
        return {k: round(v, 1) if isinstance(v, float) else v for k, v in d.items()}

    return {
        "tests": len(rows),
        "workers": len({r["worker"] for r in rows}),
        "total": total,
        "files": [{"file": k, **rnd(v)} for k, v in by_file],
        "top_tests": [rnd({k: r[k] for k in ("test", *FIELDS) if k in r}) for r in tests],
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("folder", type=Path)
    p.add_argument("--top", type=int, default=30)
    a = p.parse_args()
    print(json.dumps(summarise(load(a.folder), a.top), indent=1))


if __name__ == "__main__":
    main()
