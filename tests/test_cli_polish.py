"""The command line's answers: ``list`` without JAX, ``show``'s help of copied fields and the
did-you-mean of an unknown key."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys

import pytest

from homing_jax.cli import main
from homing_jax.launch.describe import docstring_fields, field_helps
from homing_jax.launch.overrides import split_overrides
from homing_jax.launch.presets import PRESETS, get_preset, list_presets
from homing_jax.launch.suggest import did_you_mean

_LIGHT = """
import json, sys
from homing_jax.launch.catalog import catalog
kinds = catalog()
print(json.dumps([kinds, sorted(m for m in ("jax", "mujoco", "flax") if m in sys.modules)]))
"""


def test_list_starts_no_jax_and_names_what_the_registries_hold():
    out = subprocess.run([sys.executable, "-c", _LIGHT], capture_output=True, text=True,
                         timeout=60, check=True)  # fmt: skip
    light, loaded = json.loads(out.stdout.strip().splitlines()[-1])
    assert loaded == []
    from homing_jax.learners.networks import network_names
    from homing_jax.rewards import get_reward, list_rewards
    from homing_jax.tasks.homing import OBSERVATIONS

    # the built-in systems (other tests of the session may have registered rewards of theirs)
    builtin_rewards = [
        n for n in list_rewards() if get_reward(n).__module__ == "homing_jax.rewards.library"
    ]
    assert light["rewards"] == builtin_rewards
    assert light["networks"] == network_names()
    assert light["homing obs"] == OBSERVATIONS.names()
    builtin = {n: d for n, d in list_presets().items() if n in light_names(light)}
    assert {ln.split()[0]: ln.split(None, 1)[1] for ln in light["presets"]} == builtin


def light_names(light: dict) -> list[str]:
    return [ln.split()[0] for ln in light["presets"]]


def test_list_columns_fit_the_longest_name(capsys):
    assert main(["list"]) == 0
    lines = capsys.readouterr().out.splitlines()
    rows = lines[lines.index("presets:") + 1 :]
    width = max(len(r.split()[0]) for r in rows)
    assert len(rows) == len(list_presets())
    # (a preset registered by another test may have no description)
    starts = {r.index(r.split()[1], 2 + len(r.split()[0])) for r in rows if len(r.split()) > 1}
    assert starts == {2 + width + 2}
    heads = lines[: lines.index("presets:")]
    assert len({ln.index(ln.split(":", 1)[1].lstrip()) for ln in heads}) == 1


def test_preset_description_read_without_import_equals_the_docstring():
    for name in ("generic", "dqn_homing", "facing", "facing_3a_eps0.1"):
        assert PRESETS._describe_unloaded(name) == get_preset(name).description


def test_copied_field_reads_the_help_of_its_own_class():
    @dataclasses.dataclass
    class Own:
        """A learner's static config.

        Attributes:
            loss: the TD loss, 'mse' or 'huber'.
            tau: soft target rate.
        """

        loss: str = "huber"
        tau: float = 0.0

    def preset(loss: str = "mse", tau: float = 1.0):
        """A preset.

        Args:
            loss: as in ``Own``.
            tau:
        """

    helps = field_helps([preset], [Own])
    assert helps == {"loss": "the TD loss, 'mse' or 'huber'.", "tau": "soft target rate."}
    assert docstring_fields(preset)["loss"] == "as in ``Own``."


@pytest.mark.parametrize(
    "key, known, hint",
    [
        ("n_envs", ["train.n_envs", "train.n_chunks", "learner.lr"], "'train.n_envs'"),
        ("train.n_env", ["train.n_envs", "train.stack"], "'train.n_envs'"),
        ("learner.lrr", ["learner.lr", "learner.tau", "learner.epsilon"], "'learner.lr'"),
    ],
)
def test_did_you_mean(key, known, hint):
    assert did_you_mean(key, known) == f"; did you mean {hint}?"


def test_did_you_mean_stays_quiet_without_a_near_key():
    assert did_you_mean("zzz_qqq", ["train.n_envs", "learner.lr"]) == ""


def test_generic_flat_key_suggests_its_table_entry():
    preset = get_preset("generic")
    trainer, _ = preset.build()
    with pytest.raises(KeyError, match=r"did you mean 'train\.n_envs'\?"):
        split_overrides({"n_envs": 4}, preset, trainer)


CASES_TOML = """
name = "toy-cases"
preset = "toy"
seeds = 1

[[axes.cases]]
case = "slow"
lr = 0.1

[[axes.cases]]
case = "fast"
lr = 0.4
"""


def test_eval_carries_the_case_column(tmp_path, capsys):
    from test_sweep import register_toy

    register_toy()
    spec = tmp_path / "cases.toml"
    spec.write_text(CASES_TOML)
    out = tmp_path / "run"
    assert main(["sweep", str(spec), "--out", str(out), "--quiet"]) == 0
    capsys.readouterr()
    assert main(["eval", str(out), "--quiet"]) == 0
    header = capsys.readouterr().out.splitlines()[0].split()
    assert header[:2] == ["config_id", "case"]
    rows = json.loads((out / "eval.json").read_text())
    assert [(r["config_id"], r["case"]) for r in rows] == [(0, "slow"), (1, "fast")]


def test_rollout_takes_any_scene_task_and_refuses_a_table_one(tmp_path, capsys):
    # the refusals come before any compile
    assert main(["rollout", "--task", "facing_table", "--out", str(tmp_path / "a")]) == 2
    assert "task 'facing_table' has no MJX scene to roll robots out in" in capsys.readouterr().err
    assert main(["rollout", "--task", "nope", "--out", str(tmp_path / "b")]) == 2
    assert "nope" in capsys.readouterr().err
    args = ["rollout", "--task", "facing", "--reward", "simple", "--out", str(tmp_path / "c")]
    assert main(args) == 2  # the facing task's factory takes no reward keyword
    assert "task 'facing':" in capsys.readouterr().err
