"""A new built-in task takes three files: its module, one registry line and a spec.

``tests/fixtures/ring_task.py`` is written as a built-in task would be; its registry line is
the ``"module:attribute"`` string a line of ``registry.py::TASKS`` holds, and
``tests/fixtures/ring_task.toml`` is its spec. Nothing else is edited: the launcher, the
engine and the CLI take it as they take the built-ins.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

import homing_jax as hj
from homing_jax.registry import TASKS

FIXTURES = Path(__file__).resolve().parent / "fixtures"


@pytest.fixture
def ring(monkeypatch):
    monkeypatch.syspath_prepend(str(FIXTURES))
    TASKS.register("ring_homing", "ring_task:make_ring")  # the one registry line
    yield
    TASKS.pop("ring_homing")
    sys.modules.pop("ring_task", None)


def test_a_new_task_is_registered_by_one_line_and_sweeps_from_its_spec(ring, tmp_path):
    # registered lazily, like a built-in: its description is read from the source, unimported
    sys.modules.pop("ring_task", None)
    assert TASKS.describe(load=False)["ring_homing"].startswith("A ring of ``cells`` cells")
    assert "ring_task" not in sys.modules
    res = hj.sweep(FIXTURES / "ring_task.toml", tmp_path / "run", quiet=True)
    assert len(res.summary) == 2  # the two turn costs: one compile, the task's own weight
    success = [res.metrics[c]["success_rate"] for c in range(2)]  # [seeds, chunks]
    assert all(s.shape == (2, 4) for s in success)
    assert not np.allclose(success[0], success[1])  # task.turn_cost acts
    # DQN learns to turn to the target and stop within 2,000 moves of 8 robots (a random policy
    # stops on the target in about 1 of 3 x 6 moves)
    assert min(s[:, -1].min() for s in success) > 0.5, success


def test_the_launcher_classifies_a_new_tasks_keys(ring):
    from homing_jax.launch import overrides

    trainer, hyper, static, hyper_ov = overrides.resolve(
        "generic", {"task.name": "ring_homing", "task.cells": 5, "task.turn_cost": 0.1}
    )
    assert static["task"] == {"name": "ring_homing", "cells": 5}  # a factory keyword: static
    assert hyper_ov == {"task.turn_cost": 0.1} and float(hyper.task.turn_cost) == 0.1
    assert trainer.task.obs_spec.shape == (5,)
    with pytest.raises(KeyError, match="did you mean 'task.turn_cost'"):
        overrides.resolve("generic", {"task.name": "ring_homing", "task.turn_cots": 0.1})
