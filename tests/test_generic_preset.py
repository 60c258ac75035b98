"""The generic preset: a task defined in a user's file trains through a TOML spec.

The user file and the spec are the README's own blocks ("A task of your own, swept from a
TOML spec"), so the README's example is what runs here.
"""

from __future__ import annotations

import dataclasses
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
    # the calibration's threshold is the facing task's own default, no attribute of a preset
    assert float(overrides.resolve("facing")[0].task.default_hyper().threshold) == 1.4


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


FACING_PRESETS = ("facing", "facing_5a_eps0.1", "facing_dev_nb5000_eps0.1to0.01",
                  "facing_perceptual_growth", "facing_tuned", "dqn_facing")  # fmt: skip


def test_every_facing_preset_is_a_value_of_the_generic_preset():
    # a facing preset's flat keys (the values it runs with, as `show` lists them), translated
    # into the generic preset's five tables, build the same program: task, learner and training
    # statics, the same sample sets, the same test protocol, the same hyper defaults
    import jax

    from homing_jax.experiments.facing.build import ALIASES, DERIVED, FACING, to_tables
    from homing_jax.launch import overrides
    from homing_jax.launch.generic_preset import generic

    for name in FACING_PRESETS:
        trainer = overrides.resolve(name)[0]
        values = trainer.info.static_defaults
        assert set(ALIASES) | set(DERIVED) <= set(values), name
        acting = {k: v for k, v in values.items() if v is not None}
        if acting["regime"] == "fixed":  # sim chooses the online simulator only
            del acting["sim"]
        else:  # no sample set: the data keys cannot act
            acting = {k: v for k, v in acting.items() if not ALIASES.get(k, "").startswith("data")}
        twin = generic(**to_tables(**acting))
        assert twin.static == trainer.static, name
        assert twin.task.static == trainer.task.static, name
        assert twin.learner.static == trainer.learner.static, name
        assert twin.primary_metric == trainer.primary_metric == "eval/success", name
        assert (twin.info.validate is None) == (trainer.info.validate is None), name
        chex_equal(twin.default_hyper(), trainer.default_hyper())
        if trainer.dataset is not None:
            chex_equal(twin.dataset, trainer.dataset)
        a, b = twin._evaluator.obj, trainer._evaluator.obj
        assert (a.repeats, a.max_moves, a.noise_w, a.replicate) == (
            b.repeats, b.max_moves, b.noise_w, b.replicate)  # fmt: skip
        np.testing.assert_array_equal(a.table.retina, b.table.retina)
    # the presets state only what differs from the components' defaults
    from homing_jax.engine.trainer import TrainStatic

    assert FACING["replay_size"] != TrainStatic().replay_size
    assert "batch_size" not in FACING  # TrainStatic's default, stated once
    assert jax.tree.leaves(trainer.default_hyper())  # the last preset's hyper is not empty


def chex_equal(a, b):
    import chex

    chex.assert_trees_all_equal(a, b)


def test_the_facing_study_runs_from_the_generic_preset(tmp_path):
    # the same short study written as `facing` flat keys and as `generic` tables: equal metrics
    spec_facing = tmp_path / "flat.toml"
    spec_facing.write_text(
        'name = "flat"\npreset = "facing"\nseeds = 2\n'
        "[overrides]\nn_iterations = 400\neval_every = 200\n"
        '"learner.n_b" = 0.0\n"learner.eps_l_after" = 0.1\n'
    )
    spec_generic = tmp_path / "tables.toml"
    spec_generic.write_text(
        'name = "tables"\npreset = "generic"\nseeds = 2\n'
        "[overrides]\n"
        'task = { name = "facing_table", calibration = "paper_rule" }\n'
        'learner = { name = "dsom_q" }\n'
        "train = { steps_per_chunk = 200, n_chunks = 2, eval_in_chunk = true }\n"
        'data = { name = "facing_samples" }\n'
        'eval = { name = "facing_paper" }\n'
        '"learner.n_b" = 0.0\n"learner.eps_l_after" = 0.1\n'
    )
    flat = hj.sweep(spec_facing, tmp_path / "a", quiet=True)
    tables = hj.sweep(spec_generic, tmp_path / "b", quiet=True)
    m_flat, m_tab = flat.metrics[0], tables.metrics[0]
    assert set(m_flat) == set(m_tab)
    for key in m_flat:
        np.testing.assert_allclose(m_tab[key], m_flat[key], rtol=1e-6, err_msg=key)
    assert m_flat["eval/success"].shape == (2, 2) and m_flat["eval/success"].max() > 0


def test_the_committed_generic_facing_spec_is_the_facing_preset_spec():
    # train/facing_5a_eps0.1_generic.toml builds the program of train/facing_5a_eps0.1.toml
    from homing_jax.launch import overrides, sweep

    root = Path(__file__).resolve().parents[1] / "train"
    built = []
    for name in ("facing_5a_eps0.1.toml", "facing_5a_eps0.1_generic.toml"):
        spec = sweep.parse_spec(root / name)
        (config,) = sweep.expand(spec)
        trainer, hyper, _, _ = overrides.resolve(spec.preset, config)
        built.append((trainer, hyper))
    (a, ha), (b, hb) = built
    # the statics DSOM-Q reads are equal; the replay fields (read by replay learners only, and
    # refused as overrides here) and the run's name differ
    from homing_jax.engine.inert import inert_static

    assert {"replay_size", "learning_starts"} <= set(inert_static(a))
    same = {"replay_size": 0, "learning_starts": 0, "name": ""}
    assert dataclasses.replace(a.static, **same) == dataclasses.replace(b.static, **same)
    assert (a.task.static, a.learner.static) == (b.task.static, b.learner.static)
    assert a.primary_metric == b.primary_metric == "eval/success"
    chex_equal(ha, hb)
    chex_equal(a.dataset, b.dataset)
