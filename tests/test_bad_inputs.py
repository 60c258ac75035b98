"""The user-run bad-input harness (``benchmarks/bad_inputs.py``), a fast selection in-process.

Each case must end in one ``homing-jax: error: ...`` line naming the key, value or path, exit
code 2, before anything compiles, with nothing written. The selection skips the cases that
build a DQN trainer (seconds each); the harness runs them all in child processes.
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

FAST = ["out under a file", "out is a file", "long out name", "spec name too long",
        "spec name escapes runs/", "max-chunks 0", "unknown dotted key", "override on a cases axis",
        "[overrides] key also on an axis", "spec toml broken", "eval of a missing dir",
        "eval of a damaged spec.toml", "video episodes 0", "render pose outside the floor",
        "rollout n-envs 0", "bad key=value"]  # fmt: skip


@pytest.mark.parametrize("name", FAST)
def test_bad_input_is_refused_cleanly(name, tmp_path, monkeypatch, capsys):
    files, argv, words = bad_inputs.CASES[name]
    monkeypatch.chdir(tmp_path)
    bad_inputs._setup(tmp_path, files)
    before = bad_inputs._listing(tmp_path)
    try:
        rc = main(argv)
    except SystemExit as e:  # argparse
        rc = e.code
    err = capsys.readouterr().err
    assert bad_inputs.check(rc, err, before, bad_inputs._listing(tmp_path), words) is None, err


def test_the_harness_check_catches_each_kind_of_failure():
    ok = "homing-jax: error: learner.gamma = 1.5: must be in [0, 1]\n"
    assert bad_inputs.check(2, ok, [], [], ["learner.gamma", "[0, 1]"]) is None
    assert "exit code 0" in bad_inputs.check(0, ok, [], [], [])
    tb = "Traceback (most recent call last)\n" + ok
    assert "traceback" in bad_inputs.check(2, tb, [], [], [])
    assert "compiled" in bad_inputs.check(2, "compiling x ...\n" + ok, [], [], [])
    assert "lacks" in bad_inputs.check(2, ok, [], [], ["eps_end"])
    assert "wrote ['runs']" in bad_inputs.check(2, ok, [], ["runs"], [])
