"""Nothing lost, round 3: the holes a user still found in the run directory's safety.

Each test here failed before its fix: ``eval --out`` over a run's own file, a resume into an
unwritable ``ckpt/``, ``eval`` of a half-finished run, a damaged facing sample cache, an empty
cases axis, rewards registered wrongly, a spec with a byte-order mark, an unnamed spec
difference; then the run directory's lock, SIGTERM, a full disk and the memory estimate.
Sweeps are the toy bandit of ``test_sweep`` (compiles in well under a second).
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import numpy as np
import pytest

from homing_jax.cli import main
from homing_jax.errors import UserError
from homing_jax.launch import sweep

sys.path.insert(0, str(Path(__file__).parent))
import test_sweep  # noqa: E402, F401  (registers the toy preset)

TOY = """name = "toy3"
preset = "toy"
seeds = 2

[overrides]
eps = 0.1

[axes.grid]
lr = [0.1, 0.4]
"""


def _error(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert err and err[-1].startswith("homing-jax: error: "), err
    assert "Traceback" not in "\n".join(err)
    return err[-1].removeprefix("homing-jax: error: ")


@pytest.fixture
def toy_spec(tmp_path) -> str:
    path = tmp_path / "toy.toml"
    path.write_text(TOY)
    return str(path)


@pytest.fixture
def finished(tmp_path, toy_spec) -> Path:
    out = tmp_path / "run"
    assert main(["sweep", toy_spec, "--out", str(out), "--quiet"]) == 0
    return out


# --------------------------------------------------------------------------- 1. eval --out
@pytest.mark.parametrize(
    "name", ["spec.toml", "configs.json", "summary.json", "summary.csv", "timing.json",
             "ckpt/g000_b000.msgpack", "learner/g000_b000_c0003.msgpack"],
)  # fmt: skip
def test_eval_out_over_a_file_of_the_run_is_refused(finished, capsys, name):
    target = finished / name
    before = target.read_bytes()
    capsys.readouterr()
    assert main(["eval", str(finished), "--out", str(target), "--quiet"]) == 2
    err = _error(capsys)
    assert str(target) in err and "file of the run" in err
    assert target.read_bytes() == before
    # the run is still whole: a plain eval works and writes eval.json
    assert main(["eval", str(finished), "--quiet"]) == 0
    assert json.loads((finished / "eval.json").read_text())[0]["config_id"] == 0


def test_eval_out_beside_the_run_is_allowed(finished, capsys):
    other = finished / "eval_room10.json"
    assert main(["eval", str(finished), "--out", str(other), "--quiet"]) == 0
    assert len(json.loads(other.read_text())) == 2


# --------------------------------------------------------------------------- 2. ckpt/ unwritable
def test_resume_into_an_unwritable_ckpt_folder_is_refused_before_compiling(
    tmp_path, toy_spec, capsys, monkeypatch
):
    out = tmp_path / "run"
    assert main(["sweep", toy_spec, "--out", str(out), "--quiet", "--max-chunks", "1"]) == 3
    ckpt = out / "ckpt"
    files = sorted(p.name for p in ckpt.iterdir())
    real = os.access
    # as a user without write permission sees it (chmod has no effect on root)
    monkeypatch.setattr(os, "access", lambda p, m, **kw: Path(p) != ckpt and real(p, m, **kw))
    capsys.readouterr()
    assert main(["sweep", toy_spec, "--out", str(out), "--resume", "--quiet"]) == 2
    err = _error(capsys)
    assert f"{ckpt} is not writable" in err and "--resume" in err
    assert sorted(p.name for p in ckpt.iterdir()) == files
    monkeypatch.undo()
    ckpt.rename(out / "x")
    ckpt.write_text("")  # a file where the folder belongs
    assert main(["sweep", toy_spec, "--out", str(out), "--resume", "--quiet"]) == 2
    assert f"{ckpt} is a file" in _error(capsys)


# --------------------------------------------------------------------------- 3. eval of a part
def test_eval_of_a_half_finished_run_is_refused_unless_partial(tmp_path, capsys):
    spec = tmp_path / "s.toml"
    spec.write_text(TOY.replace("seeds = 2", "seeds = 4\nmax_batch = 4"))  # a batch per config
    out = tmp_path / "run"
    assert main(["sweep", str(spec), "--out", str(out), "--quiet", "--max-chunks", "2"]) == 3
    capsys.readouterr()
    assert main(["eval", str(out), "--quiet"]) == 2
    err = _error(capsys)
    assert "has not finished (4 of 8 runs have a learner, at chunk 2 of 3; configs 1 never " \
           "started)" in err and "--partial" in err and "--resume" in err  # fmt: skip
    assert not (out / "eval.json").exists()
    assert main(["eval", str(out), "--quiet", "--partial"]) == 0
    assert "testing its learners as they are" in capsys.readouterr().err
    assert [r["config_id"] for r in json.loads((out / "eval.json").read_text())] == [0]
    assert main(["sweep", str(spec), "--out", str(out), "--quiet", "--resume"]) == 0
    assert main(["eval", str(out), "--quiet"]) == 0  # finished: no refusal
    assert len(json.loads((out / "eval.json").read_text())) == 2


# --------------------------------------------------------------------------- 4. sample cache
def test_damaged_sample_cache_is_recorded_again(tmp_path, monkeypatch, capsys):
    from homing_jax.tasks import facing_data

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    good = facing_data.cached_samples("table", n=64, seed=123)
    [path] = (tmp_path / "homing_jax" / "facing_cache").glob("samples_*table_64_seed123.npz")
    whole = path.read_bytes()
    for damage in (whole[: len(whole) // 2], b"", b"not a zip at all"):
        path.write_bytes(damage)
        capsys.readouterr()
        again = facing_data.cached_samples("table", n=64, seed=123)
        err = capsys.readouterr().err
        assert f"{path}: damaged sample cache" in err and "recording the set again" in err
        np.testing.assert_array_equal(np.asarray(again.obs), np.asarray(good.obs))
        np.testing.assert_array_equal(np.asarray(again.action), np.asarray(good.action))
        assert path.read_bytes() == whole  # rewritten whole


# --------------------------------------------------------------------------- 5. cases = []
def test_an_empty_cases_axis_is_refused(tmp_path, capsys):
    spec = tmp_path / "s.toml"
    spec.write_text('preset = "toy"\n[axes]\ncases = []\n')
    assert main(["sweep", str(spec), "--out", str(tmp_path / "r")]) == 2
    assert "'axes.cases' is an empty list" in _error(capsys)
    assert not (tmp_path / "r").exists()


# --------------------------------------------------------------------------- 6. register_reward
def test_register_reward_refuses_what_it_cannot_use():
    from homing_jax.rewards.registry import list_rewards, register_reward

    with pytest.raises(UserError, match="reward 'nl3_int'.*got a Python int"):
        register_reward("nl3_int")(42)
    with pytest.raises(UserError, match="reads names 'no_such_weight'.*known: found"):
        register_reward("nl3_reads", reads=("found", "no_such_weight"))
    with pytest.raises(UserError, match="lidar_reads names|reads names 'nope'"):
        register_reward("nl3_lidar", reads=("found",), lidar_reads=("nope",))

    def my_reward(inputs, hyper):
        return 0.0, {}

    with pytest.raises(UserError, match=r'@register_reward\("my_reward"\).*function my_reward'):
        register_reward(my_reward)
    assert not {"nl3_int", "nl3_reads", "nl3_lidar", "my_reward"} & set(list_rewards())


def test_bare_register_reward_in_user_code_is_one_clean_line(tmp_path, capsys):
    user = tmp_path / "r.py"
    user.write_text("import homing_jax as hj\n\n@hj.register_reward\ndef mine(x, h):\n"
                    "    return 0.0, {}\n")  # fmt: skip
    assert main(["--import", str(user), "list"]) == 2
    assert "register_reward needs a name" in _error(capsys)


# --------------------------------------------------------------------------- 7. messages
def test_spec_with_a_byte_order_mark_is_read(tmp_path):
    spec = tmp_path / "bom.toml"
    spec.write_bytes(b"\xef\xbb\xbf" + TOY.encode())
    parsed = sweep.parse_spec(spec)
    assert parsed.name == "toy3" and parsed.grid == {"lr": [0.1, 0.4]}


def test_resume_with_a_changed_override_names_the_key(tmp_path, toy_spec, capsys):
    out = tmp_path / "run"
    assert main(["sweep", toy_spec, "--out", str(out), "--quiet", "--max-chunks", "1"]) == 3
    capsys.readouterr()
    assert main(["sweep", toy_spec, "eps=0.3", "--out", str(out), "--resume", "--quiet"]) == 2
    err = _error(capsys)
    assert "spec differs" in err and "overrides.eps = 0.3 here, 0.1 in the run" in err
