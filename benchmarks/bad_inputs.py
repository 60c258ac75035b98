"""Bad inputs a user may give the CLI, each of which must end in one clean line.

Every case runs ``homing-jax`` in a child process in a scratch folder and passes when the
child exits with code 2, prints no traceback and no compile notice, its last stderr line is
``homing-jax: error: ...`` containing the expected words, and it wrote nothing (the scratch
folder holds only what the case set up). Prints one line per case and a JSON summary::

    python benchmarks/bad_inputs.py            # all cases
    python benchmarks/bad_inputs.py -k gamma   # cases whose name contains "gamma"

``tests/test_bad_inputs.py`` runs the same cases in-process (:data:`CASES`, :func:`check`).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

# name -> (files to create {relative path: text}, argv, words the error must contain)
_DQN = 'name = "d"\npreset = "dqn_homing"\n'
_FACING = 'name = "f"\npreset = "facing"\n'
CASES: dict[str, tuple[dict[str, str], list[str], list[str]]] = {
    "out under a file": ({"f": "x"}, ["train", "facing", "--out", "f/run"], ["f", "is a file"]),
    "out is a file": ({"f": "x"}, ["train", "facing", "--out", "f"], ["--out f is a file"]),
    "long out name": ({}, ["train", "facing", "--out", "r" * 300], ["255"]),
    "spec name too long": (
        {"s.toml": f'name = "{"n" * 300}"\npreset = "facing"\n'},
        ["sweep", "s.toml"],
        ["spec name", "100 characters"],
    ),  # fmt: skip
    "spec name escapes runs/": (
        {"s.toml": 'name = "../escaped"\npreset = "facing"\n'},
        ["sweep", "s.toml"],
        ["spec name", "'../escaped'"],
    ),  # fmt: skip
    "max-chunks 0": ({}, ["train", "facing", "--max-chunks", "0"], ["--max-chunks", ">= 1"]),
    "seeds 0": ({}, ["train", "facing", "--seeds", "0"], ["seeds"]),
    "gamma above 1": (
        {},
        ["train", "dqn_homing", "learner.gamma=1.5"],
        ["learner.gamma", "1.5", "[0, 1]"],
    ),  # fmt: skip
    "eps_end above 1": (
        {},
        ["train", "dqn_homing", "exploration.eps_end=2"],
        ["exploration.eps_end", "[0, 1]"],
    ),  # fmt: skip
    "eps_start negative": (
        {},
        ["train", "dqn_homing", "exploration.eps_start=-0.1"],
        ["exploration.eps_start", "[0, 1]"],
    ),  # fmt: skip
    "learning_starts unreachable": (
        {},
        ["train", "dqn_homing", "learning_starts=1e9"],
        ["learning_starts", "1000000000"],
    ),  # fmt: skip
    "unknown dotted key": (
        {},
        ["train", "facing", "learner.lrr=0.1"],
        ["learner.lrr", "known"],
    ),  # fmt: skip
    "unknown key": ({}, ["train", "facing", "nonsense=1"], ["nonsense"]),
    "override on a grid axis": (
        {"s.toml": _DQN + '[axes.grid]\n"learner.lr" = [1e-3, 3e-3]\n'},
        ["sweep", "s.toml", "learner.lr=0.1"],
        ["learner.lr", "axes"],
    ),  # fmt: skip
    "override on a cases axis": (
        {
            "s.toml": _FACING + '[[axes.cases]]\n"learner.n_b" = 0.0\n'
            '[[axes.cases]]\n"learner.n_b" = 5000.0\n'
        },
        ["sweep", "s.toml", "learner.n_b=1"],
        ["learner.n_b", "axes"],
    ),  # fmt: skip
    "[overrides] key also on an axis": (
        {"s.toml": _DQN + '[overrides]\n"learner.lr" = 0.1\n[axes.grid]\n"learner.lr" = [1e-3]\n'},
        ["sweep", "s.toml"],
        ["learner.lr", "[overrides]", "axes"],
    ),  # fmt: skip
    "spec toml broken": ({"s.toml": "name = [\n"}, ["sweep", "s.toml"], ["s.toml"]),
    "eval of a missing dir": ({}, ["eval", "nowhere"], ["nowhere"]),
    "eval of a damaged spec.toml": (
        {"run/spec.toml": "name = [\n", "run/configs.json": "{}"},
        ["eval", "run"],
        ["spec.toml"],
    ),  # fmt: skip
    "video of a missing dir": ({}, ["video", "nowhere"], ["nowhere"]),
    "video episodes 0": ({}, ["video", "nowhere", "--episodes", "0"], ["--episodes", ">= 1"]),
    "render pose outside the floor": (
        {},
        ["render", "room8", "--pose", "100", "100", "0"],
        ["--pose", "outside", "room8"],
    ),  # fmt: skip
    "render unknown scene": ({}, ["render", "no_such_room"], ["no_such_room"]),
    "rollout n-envs 0": ({}, ["rollout", "--n-envs", "0"], ["--n-envs"]),
    "unknown preset": ({}, ["train", "no_such_preset"], ["no_such_preset"]),
    "bad key=value": ({}, ["train", "facing", "=3"], ["key=value"]),
}


def _setup(root: Path, files: dict[str, str]) -> None:
    for rel, text in files.items():
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        (root / rel).write_text(text)


def _listing(root: Path) -> list[str]:
    return sorted(p.relative_to(root).as_posix() for p in root.rglob("*"))


def check(rc: int, err: str, before: list[str], after: list[str], words: list[str]) -> str | None:
    """Why a case's outcome is not a clean refusal (None when it is)."""
    lines = [ln for ln in err.splitlines() if ln.strip()]
    if rc != 2:
        return f"exit code {rc}, expected 2"
    if "Traceback" in err:
        return "traceback printed"
    if any(ln.startswith("compiling ") for ln in lines):
        return "compiled before refusing"
    if not lines or not lines[-1].startswith("homing-jax: error: "):
        return f"last line is not 'homing-jax: error: ...': {lines[-1:]}"
    missing = [w for w in words if w not in lines[-1]]
    if missing:
        return f"message lacks {missing}: {lines[-1][:300]}"
    if after != before:
        return f"wrote {sorted(set(after) - set(before))}"
    return None


def run_case(name: str, root: Path) -> tuple[str | None, float]:
    """Run one case in a child process under ``root``; ``(why it failed or None, seconds)``."""
    files, argv, words = CASES[name]
    _setup(root, files)
    before = _listing(root)
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])}
    t0 = time.perf_counter()
    p = subprocess.run([sys.executable, "-m", "homing_jax.cli", *argv], cwd=root, env=env,
                       capture_output=True, text=True, timeout=600)  # fmt: skip
    return check(p.returncode, p.stderr, before, _listing(root), words), time.perf_counter() - t0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-k", default="", help="only cases whose name contains this")
    args = ap.parse_args()
    names = [n for n in CASES if args.k in n]
    failed = {}
    for name in names:
        with tempfile.TemporaryDirectory() as d:
            why, s = run_case(name, Path(d))
        tail = "" if why is None else f": {why}"
        print(f"{'ok  ' if why is None else 'FAIL'} {name} ({s:.1f} s){tail}")
        if why is not None:
            failed[name] = why
    print(json.dumps({"cases": len(names), "passed": len(names) - len(failed),
                      "failed": len(failed)}))  # fmt: skip
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
