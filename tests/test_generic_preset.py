"""The generic preset: a task defined in a user's file trains through a TOML spec.

The user file and the spec are the README's own blocks ("A task of your own, swept from a
TOML spec"), so the README's example is what runs here.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

import homing_jax as hj

README = Path(__file__).resolve().parents[1] / "README.md"


def _block(lang: str, first_line: str) -> str:
    for body in re.findall(rf"```{lang}\n(.*?)```", README.read_text(), re.S):
        if body.startswith(first_line):
            return body
    raise AssertionError(f"README has no {lang} block starting with {first_line!r}")


def test_a_user_file_task_sweeps_from_a_toml_spec(tmp_path):
    (tmp_path / "my_corridor.py").write_text(_block("python", "# my_corridor.py"))
    spec = tmp_path / "corridor.toml"
    spec.write_text(_block("toml", "# corridor.toml"))
    res = hj.sweep(spec, tmp_path / "run", quiet=True)
    assert len(res.summary) == 4  # 2 learning rates x 2 step rewards, one compile
    loss = [res.metrics[c]["loss"] for c in range(4)]  # [seeds, chunks] each
    assert all(x.shape == (2, 3) for x in loss)
    # every config differs: both axes act
    assert len({np.round(x, 6).tobytes() for x in loss}) == 4
    # the learner walks right: DQN learns the corridor within 450 moves of 4 robots
    success = np.stack([res.metrics[c]["success_rate"][:, -1] for c in range(4)])
    assert success.min() > 0.5, success


def test_no_preset_sets_an_attribute_on_its_trainer_after_construction():
    # every attribute a built-in preset's trainer holds is one Trainer.__init__ sets (what a
    # preset tells the launcher is trainer.info, given at construction)
    from homing_jax.engine.trainer_types import PresetInfo
    from homing_jax.launch import overrides

    base = set(vars(overrides.resolve("generic", {"task": {"obs": "lidar"}})[0]))
    for name in ("facing", "facing_5a_eps0.1", "dqn_room8_table1", "dqn_partitions_table2"):
        trainer = overrides.resolve(name)[0]
        assert set(vars(trainer)) == base, name
        assert isinstance(trainer.info, PresetInfo)
    assert overrides.resolve("dqn_room8_table1")[0].info.reference_levels[0].value == 1.0
    assert overrides.resolve("facing")[0].info.calibration.threshold == 1.4


def test_every_dqn_preset_is_a_value_of_the_generic_preset():
    # a DQN preset's flat keys (their values as `show` lists them) translated into the generic
    # preset's tables build the same task, learner and training statics: the preset holds
    # values, and each default lives in its component's class
    from homing_jax.experiments.homing.build import ALIASES, DQN_HOMING, to_tables
    from homing_jax.launch import overrides
    from homing_jax.launch.generic_preset import generic_parts

    for name in ("dqn_homing", "dqn_room8_table1", "dqn_partitions_table2", "dqn_batch_size",
                 "dqn_fast"):  # fmt: skip
        trainer = overrides.resolve(name)[0]
        values = trainer.info.static_defaults
        assert set(values) == set(ALIASES), name
        tables = to_tables({k: v for k, v in values.items() if v is not None})
        task, learner, static = generic_parts(**tables, name=trainer.static.name)
        assert static == trainer.static, name
        assert task.static == trainer.task.static, name
        assert learner.static == trainer.learner.static, name
    # the dqn_homing preset states only what differs from the components' defaults
    from homing_jax.engine.trainer import TrainStatic

    assert DQN_HOMING["n_envs"] != TrainStatic().n_envs
    assert "replay_size" not in DQN_HOMING  # TrainStatic's default, stated once
