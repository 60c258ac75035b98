"""``homing-jax`` sub-commands end to end on the toy bandit preset of ``test_sweep``."""

from __future__ import annotations

import csv
import json

import pytest
from test_sweep import register_toy

from homing_jax.cli import main, parse_assignments, parse_value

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
    capsys.readouterr()
    assert main(["eval", str(out)]) == 0
    table = capsys.readouterr().out
    assert "eval/greedy_mean" in table and "_min" not in table  # means only; JSON has the rest
    rows = json.loads((out / "eval.json").read_text())
    assert rows[1]["config_id"] == 1 and "eval/greedy_mean_min" in rows[1]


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


# --------------------------------------------------------------------------- user errors


def _error(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("homing-jax: error: "), err  # one line, no trace
    return err[0].removeprefix("homing-jax: error: ")


def _spec(tmp_path, text: str, name: str = "s.toml"):
    path = tmp_path / name
    path.write_text(text)
    return str(path)


def test_missing_spec_file(tmp_path, capsys):
    assert main(["sweep", str(tmp_path / "nope.toml")]) == 2
    assert (
        _error(capsys)
        == f"spec file {tmp_path / 'nope.toml'} not found (expected a TOML sweep spec)"
    )


def test_out_is_a_file_checked_before_planning(tmp_path, capsys):
    out = tmp_path / "f.txt"
    out.write_text("")
    # the spec's override key is bad too: the cheap --out check must speak first
    spec = _spec(tmp_path, 'preset = "toy"\n[overrides]\ngamma = 0.9\n')
    assert main(["sweep", spec, "--out", str(out)]) == 2
    assert (
        _error(capsys) == f"--out {out} is a file; expected a run directory (new, or to --resume)"
    )
    assert main(["train", "toy", "--out", str(out)]) == 2
    assert _error(capsys).startswith(f"--out {out} is a file")


def test_resume_without_a_run(tmp_path, capsys):
    assert main(["train", "toy", "--out", str(tmp_path / "new"), "--resume"]) == 2
    assert _error(capsys) == (
        f"nothing to resume in {tmp_path / 'new'} (no spec.toml); drop --resume to start it"
    )


@pytest.mark.parametrize(
    ("body", "message"),
    [
        ("x = 1 / 0\n", "--import '{p}' failed: bad.py:1: ZeroDivisionError: division by zero"),
        (None, "--import '{p}': no such file (expected a .py file)"),
    ],
)
def test_import_flag_that_raises_or_is_missing(body, message, tmp_path, capsys):
    path = tmp_path / "bad.py"
    if body is not None:
        path.write_text(body)
    assert main(["--import", str(path), "list"]) == 2
    assert _error(capsys) == message.format(p=path)


def test_import_of_a_missing_module(capsys):
    assert main(["--import", "no_such_module_hj", "list"]) == 2
    assert _error(capsys) == (
        "--import 'no_such_module_hj': no module named 'no_such_module_hj' (expected an "
        "importable module name or a .py file)"
    )


def test_spec_import_that_raises(tmp_path, capsys):
    (tmp_path / "broken.py").write_text("import json\n\nraise RuntimeError('no rewards today')\n")
    spec = _spec(tmp_path, 'preset = "toy"\nimports = ["broken.py"]\n')
    out = tmp_path / "run"
    assert main(["sweep", spec, "--out", str(out)]) == 2
    assert _error(capsys) == (
        f"spec imports '{tmp_path / 'broken.py'}' failed: broken.py:3: RuntimeError: "
        "no rewards today"
    )
    assert not out.exists()


@pytest.mark.parametrize(
    ("override", "message"),
    [
        # the toy's counts stand for any preset's (facing's n_iterations, eval_every: same rule)
        ("n_chunks = 0", "must be an integer >= 1 (default 3), got 0"),
        ("n_chunks = -2", "must be an integer >= 1 (default 3), got -2"),
        ('n_chunks = "many"', "must be an integer >= 1 (default 3), got 'many'"),
        ("n_chunks = 2000.5", "must be an integer >= 1 (default 3), got 2000.5"),
        ("iterations_per_chunk = 0", "must be an integer >= 1 (default 8), got 0"),
    ],
)
def test_bad_counts_fail_before_anything_is_written(override, message, tmp_path, capsys):
    spec = _spec(tmp_path, f'preset = "toy"\n[overrides]\n{override}\n')
    out = tmp_path / "run"
    assert main(["sweep", spec, "--out", str(out)]) == 2
    key = override.split(" = ")[0]
    value = override.split(" = ")[1]
    assert _error(capsys) == (  # the point first, then the config it is in
        f"static key '{key}' of preset 'toy' {message} "
        f"(config 0: {{'{key}': {parse_value(value)!r}}})"
    )
    assert not out.exists()  # nothing written: a rerun into the same folder works
    fixed = _spec(tmp_path, 'preset = "toy"\n[overrides]\nn_chunks = 1\n')
    assert main(["sweep", fixed, "--out", str(out), "--quiet"]) == 0


def test_integral_float_count_is_an_int(tmp_path):
    spec = _spec(tmp_path, 'preset = "toy"\n[overrides]\nn_chunks = 2e0\n')
    assert main(["sweep", spec, "--out", str(tmp_path / "r"), "--quiet"]) == 0
    cfg = json.loads((tmp_path / "r" / "configs.json").read_text())
    assert cfg["configs"][0]["static"] == {"n_chunks": 2}


def test_random_count_without_keys(tmp_path, capsys):
    spec = _spec(tmp_path, 'preset = "toy"\n[axes.random]\ncount = 5\n')
    assert main(["sweep", spec, "--out", str(tmp_path / "r")]) == 2
    assert _error(capsys).startswith("[axes.random] has count = 5 but no keys;")


def test_many_groups_need_yes(tmp_path, capsys):
    spec = _spec(tmp_path, 'preset = "toy"\nmax_groups = 2\n[axes.grid]\nn_arms = [2, 3, 4]\n')
    out = tmp_path / "r"
    assert main(["sweep", spec, "--out", str(out)]) == 2
    assert _error(capsys) == (
        "the spec makes 3 static groups, one compile each (often minutes), more than "
        "max_groups = 2; rerun with --yes (or set max_groups in the spec) to run them all"
    )
    assert not out.exists()
    assert main(["sweep", spec, "--out", str(out), "--quiet", "--yes"]) == 0
    assert "max_groups = 3" in (out / "spec.toml").read_text()  # eval/resume plan the same
    assert main(["eval", str(out), "--quiet"]) == 0


def test_default_group_cap_is_32(tmp_path, capsys):
    from homing_jax.launch.sweep_spec import MAX_GROUPS, parse_spec

    assert MAX_GROUPS == 32 and parse_spec({"preset": "toy"}).max_groups == 32
    grid = ", ".join(str(n) for n in range(2, 35))  # 33 static groups
    spec = _spec(tmp_path, f'preset = "toy"\n[axes.grid]\nn_arms = [{grid}]\n')
    assert main(["sweep", spec, "--out", str(tmp_path / "r")]) == 2
    assert _error(capsys).startswith("the spec makes 33 static groups")


def test_eval_of_a_folder_without_a_run(tmp_path, capsys):
    assert main(["eval", str(tmp_path)]) == 2
    assert _error(capsys) == f"{tmp_path} is not a run directory (no spec.toml)"


# --------------------------------------------------------------------------- show, overrides


def test_show_lists_static_and_traced_keys(capsys, monkeypatch):
    monkeypatch.setenv("COLUMNS", "100")
    assert main(["show", "toy"]) == 0
    text = capsys.readouterr().out
    static, traced = text.split("traced keys")
    assert static.index("static keys") < static.index("n_arms")  # grouped: static first
    rows = {ln.split()[0]: ln.split() for ln in text.splitlines() if ln and ln[0] != " "}
    assert rows["n_arms"][:3] == ["n_arms", "int", "3"]  # one line per key: its value
    assert rows["sleep_s"][:3] == ["sleep_s", "float", "0.0"]
    assert rows["lr"][:3] == ["lr", "float32", "0.2"] and "lr " in traced
    assert set(rows) >= {"n_chunks", "iterations_per_chunk", "reward", "eps"}
    assert all(len(ln) <= 100 for ln in text.splitlines())  # help cut to the width


def test_show_gives_the_values_a_preset_runs_with(capsys):
    # dqn_room8_table1 sets obs, network and max_steps through **kwargs: their real values
    assert main(["show", "dqn_room8_table1"]) == 0
    rows = {ln.split()[0]: ln.split() for ln in capsys.readouterr().out.splitlines() if ln}
    assert rows["obs"][2] == "'camera_lidar'" and rows["network"][2] == "'nature_cnn'"
    assert rows["max_steps"][2] == "60" and rows["stack"][2] == "4"
    assert "[inert:" in " ".join(rows["learner.lr"])  # adaptive_lr: refused as an override


def test_show_reads_help_from_attributes():
    from homing_jax.launch.describe import docstring_fields

    class Cfg:
        """A config.

        Attributes:
            lr: learning rate, a long sentence that
                goes on here.
            a / b: shared help.
            c, d (int): also shared.
        """

    assert docstring_fields(Cfg) == {
        "lr": "learning rate, a long sentence that goes on here.",
        "a": "shared help.", "b": "shared help.", "c": "also shared.", "d": "also shared.",
    }  # fmt: skip


def test_sweep_overrides_merge_into_the_spec(tmp_path, capsys):
    spec = _spec(tmp_path, TOY_TOML)
    out = tmp_path / "r"
    assert main(["sweep", spec, "eps=0.3", "n_arms=2", "--out", str(out), "--quiet"]) == 0
    cfg = json.loads((out / "configs.json").read_text())
    assert [c["overrides"] for c in cfg["configs"]] == [
        {"eps": 0.3, "n_arms": 2, "lr": 0.1}, {"eps": 0.3, "n_arms": 2, "lr": 0.4},
    ]  # fmt: skip
    assert main(["sweep", spec, "gamma=1", "--out", str(tmp_path / "r2")]) == 2
    assert "unknown override key 'gamma'" in _error(capsys)
    assert main(["sweep", spec, "lr=0.2", "--out", str(tmp_path / "r3")]) == 2
    assert _error(capsys) == (
        f"{spec}: lr vary on the spec's axes; an override would be replaced by them "
        "(edit the axes instead)"
    )


def test_help_texts(capsys):
    from homing_jax.cli import build_parser

    top = build_parser().format_help()
    assert "``" not in top and "`" not in top
    for cmd, words in [
        ("sweep", ["train/sweeps/quickstart.toml", "--yes", "key=value", "runs/<spec name>"]),
        ("train", ["(default runs/<preset>_<YYYYmmdd-", "a new one per call"]),
        ("rollout", ["robots stepped in parallel", "moves of every robot", "PRNG seed"]),
        ("render", ["PNG file to write", "camera image width"]),
    ]:
        with pytest.raises(SystemExit):
            main([cmd, "--help"])
        text = " ".join(capsys.readouterr().out.split())
        for w in words:
            assert w in text, (cmd, w)
    from pathlib import Path

    assert (Path(__file__).parents[1] / "train/sweeps/quickstart.toml").exists()


def test_render_writes_the_png(tmp_path, capsys):
    # the sensors render the view (sensors.views), io draws it (io.images knows no sensor)
    out = tmp_path / "pics" / "view.png"
    args = ["render", "room8", "--out", str(out), "--width", "16", "--height", "12"]
    assert main([*args, "--pose", "0", "0", "90"]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert f"wrote {out}" in capsys.readouterr().out


def test_show_generic_lists_the_fields_of_its_tables(capsys):
    assert main(["show", "generic"]) == 0
    keys = {ln.split()[0] for ln in capsys.readouterr().out.splitlines() if ln.strip()}
    assert {"train.n_envs", "train.adaptive_lr", "learner.network", "task.obs"} <= keys
    assert "learner.obs_shape" not in keys  # set from the task, not a key
