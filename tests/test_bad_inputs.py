"""The user-run bad-input harness (``benchmarks/bad_inputs.py``): every case, in-process.

Each case must end in one ``homing-jax: error: ...`` line naming the key, value or path, exit
code 2, before anything compiles, with nothing written. In-process the whole table takes
~40 s on 2 loaded cores (trainers are built once and cached); the harness runs each case in a
child process, as a user would.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

from homing_jax.cli import main

_spec = importlib.util.spec_from_file_location(
    "bad_inputs", Path(__file__).parents[1] / "benchmarks" / "bad_inputs.py"
)
bad_inputs = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(bad_inputs)

_BY_NAME = bad_inputs._BY_NAME  # the harness's table by case name (names are distinct)


def run_in_process(case, root: Path, monkeypatch, capsys) -> str | None:
    """Run ``case`` through :func:`main` in ``root``: why it is not a clean refusal, or None."""
    monkeypatch.chdir(root)
    bad_inputs.prepare(case, root)
    before = bad_inputs.listing(root)
    capsys.readouterr()
    try:
        rc = main(case.argv)
    except SystemExit as e:  # argparse
        rc = e.code
    err = capsys.readouterr().err
    why = bad_inputs.check(rc, err, before, bad_inputs.listing(root), case.words)
    return None if why is None else f"{why}\n{err}"


@pytest.mark.parametrize("name", sorted(_BY_NAME))
def test_bad_input_is_refused_cleanly(name, tmp_path, monkeypatch, capsys):
    why = run_in_process(_BY_NAME[name], tmp_path, monkeypatch, capsys)
    assert why is None, why


def test_the_harness_check_catches_each_kind_of_failure():
    ok = "homing-jax: error: learner.gamma = 1.5: must be in [0, 1]\n"
    assert bad_inputs.check(2, ok, [], [], ["learner.gamma", "[0, 1]"]) is None
    assert "exit code 0" in bad_inputs.check(0, ok, [], [], [])
    tb = "Traceback (most recent call last)\n" + ok
    assert "traceback" in bad_inputs.check(2, tb, [], [], [])
    assert "compiled" in bad_inputs.check(2, "compiling x ...\n" + ok, [], [], [])
    assert "lacks" in bad_inputs.check(2, ok, [], [], ["eps_end"])
    assert "wrote ['runs']" in bad_inputs.check(2, ok, [], ["runs"], [])


def test_the_table_has_a_hundred_distinct_cases_of_every_command():
    names = [c.name for c in bad_inputs.CASES]
    assert len(set(names)) == len(names) >= 100
    commands = {next((a for a in c.argv if not a.startswith("-")), "") for c in bad_inputs.CASES}
    every = {"train", "sweep", "eval", "show", "list", "video", "rollout", "render", "bench"}
    assert every <= commands
