"""``homing-jax`` sub-commands end to end on the toy bandit preset of ``test_sweep``."""

from __future__ import annotations

import csv
import json

import pytest
from test_sweep import register_toy

from homing_jax.cli import main, parse_assignments

TOY_TOML = """
name = "toy-cli"
preset = "toy"
seeds = 2

[overrides]
eps = 0.1

[axes.grid]
lr = [0.1, 0.4]
"""


@pytest.fixture(autouse=True)
def _toy():
    register_toy()


@pytest.mark.parametrize("cmd", [[], ["list"], ["train"], ["sweep"], ["eval"], ["bench"],
                                 ["rollout"], ["render"]])  # fmt: skip
def test_help_on_every_command(cmd, capsys):
    with pytest.raises(SystemExit) as e:
        main([*cmd, "--help"])
    assert e.value.code == 0 and "usage" in capsys.readouterr().out


def test_parse_assignments():
    got = parse_assignments(["lr=3e-4", "reward=simple", "n=4", "sizes=[1, 2]", "flag=true"])
    assert got == {"lr": 3e-4, "reward": "simple", "n": 4, "sizes": [1, 2], "flag": True}
    with pytest.raises(ValueError, match="key=value"):
        parse_assignments(["lr"])
    # counts written with an exponent are ints; JSON objects (shell-friendly) and TOML tables
    # both give dicts; a path stays a string; a broken bracketed value is an error, not a string
    got = parse_assignments(["replay_size=1e5", "lr=1e-4", 'net={"hidden_sizes": [256, 256]}',
                             "net2={hidden_sizes = [8]}", "init=/a/b.msgpack"])  # fmt: skip
    assert got == {"replay_size": 100_000, "lr": 1e-4, "net": {"hidden_sizes": [256, 256]},
                   "net2": {"hidden_sizes": [8]}, "init": "/a/b.msgpack"}  # fmt: skip
    assert isinstance(got["replay_size"], int)
    with pytest.raises(ValueError, match="neither TOML nor JSON"):
        parse_assignments(["sizes=[1, 2"])


def test_sweep_resume_and_eval(tmp_path, capsys):
    spec = tmp_path / "toy.toml"
    spec.write_text(TOY_TOML)
    out = tmp_path / "run"
    assert main(["sweep", str(spec), "--out", str(out), "--quiet", "--max-chunks", "2"]) == 3
    assert main(["sweep", str(spec), "--out", str(out)]) == 2  # exists: needs --resume
    assert "--resume" in capsys.readouterr().err
    assert main(["sweep", str(spec), "--out", str(out), "--resume"]) == 0
    printed = capsys.readouterr().out
    assert "level" in printed and "lr" in printed  # the summary table
    with open(out / "summary.csv") as f:
        rows = list(csv.DictReader(f))
    assert [float(r["lr"]) for r in rows] == [0.1, 0.4]
    assert main(["eval", str(out)]) == 0
    assert json.loads((out / "eval.json").read_text())[1]["config_id"] == 1


def test_train_with_overrides(tmp_path):
    out = tmp_path / "t"
    assert main(["train", "toy", "lr=0.3", "n_arms=2", "--seeds", "2", "--out", str(out),
                 "--quiet"]) == 0  # fmt: skip
    cfg = json.loads((out / "configs.json").read_text())
    assert cfg["configs"][0]["overrides"] == {"lr": 0.3, "n_arms": 2}
    assert [r["run_id"] for r in cfg["runs"]] == ["c0000_s00", "c0000_s01"]


@pytest.mark.parametrize(
    ("argv", "match"),
    [
        (["train", "nope"], "unknown preset 'nope'; known:"),
        (["train", "toy", "lr=-1"], "'lr' must be >= 0"),
        (["train", "toy", "--seeds", "0"], "seeds"),
        (["train", "toy", "gamma=0.9"], "unknown override key 'gamma'"),
        (["bench", "nope"], "unknown benchmark 'nope'"),
    ],
)
def test_errors_name_the_problem(argv, match, tmp_path, capsys):
    assert main([*argv, "--out", str(tmp_path / "o")] if argv[0] == "train" else argv) == 2
    assert match in capsys.readouterr().err


def test_list_shows_presets_and_rewards(capsys):
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    for word in ["tasks:", "scenes:", "rewards:", "learners:", "presets:", "toy"]:
        assert word in out


USER_REWARD = """
import jax.numpy as jnp
import homing_jax as hj

@hj.register_reward("{name}")
def bonus(x: hj.RewardInputs, hyper):
    r = jnp.where(x.action == 0, 2.0, 0.0)
    return r, {{"bonus": r}}
"""


def test_user_reward_file_in_spec_and_flag(tmp_path):
    from homing_jax.rewards import get_reward

    (tmp_path / "my_rewards.py").write_text(USER_REWARD.format(name="test_spec_file_reward"))
    spec = tmp_path / "s.toml"
    spec.write_text(
        'preset = "toy"\nimports = ["my_rewards.py"]\n'
        '[overrides]\nreward = "test_spec_file_reward"\n'
    )
    assert main(["sweep", str(spec), "--out", str(tmp_path / "a"), "--quiet"]) == 0
    assert get_reward("test_spec_file_reward")
    (tmp_path / "other.py").write_text(USER_REWARD.format(name="test_flag_file_reward"))
    argv = ["--import", str(tmp_path / "other.py"), "train", "toy", "reward=test_flag_file_reward"]
    assert main([*argv, "--out", str(tmp_path / "b"), "--quiet"]) == 0
