"""Bad inputs a user may give the CLI, each of which must end in one clean line.

Every case runs ``homing-jax`` in a child process in a scratch folder and passes when the
child exits with code 2, prints no traceback and no compile notice, its last stderr line is
``homing-jax: error: ...`` containing the expected words, and it wrote nothing (the scratch
folder holds only what the case set up). Prints one line per case and a JSON summary::

    python benchmarks/bad_inputs.py            # all cases
    python benchmarks/bad_inputs.py -k gamma   # cases whose name contains "gamma"
    python benchmarks/bad_inputs.py -j 4       # four child processes at a time

The cases are one table (:data:`CASES`): a name, the argv, the words the error line must
contain, and the files the case starts from (a spec ``s.toml``, a damaged run directory ...).
``run`` cases start from a run directory ``run/`` of a spec that was begun (``spec.toml`` and
``configs.json`` written, as ``sweep`` writes them before its first chunk) and, with
``learner=True``, one committed chunk whose learner is all zeros; nothing compiles. Every
error must come before anything compiles, so each case takes seconds.
``tests/test_bad_inputs.py`` runs them in-process (:func:`prepare`, :func:`check`).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
import tomllib
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import NamedTuple


class Case(NamedTuple):
    """One bad input: ``argv`` of ``homing-jax``, words its error line must hold, its files."""

    name: str
    argv: list[str]
    words: list[str]
    files: dict[str, str | bytes] = {}  # relative path -> text (a str ending in "/": a folder)
    run: str | None = None  # spec text of a begun run directory at run/ (before `files`)
    learner: bool = False  # give run/ one committed chunk (a zero learner)


_DQN = 'name = "d"\npreset = "dqn_homing"\n'
_F = 'name = "f"\npreset = "facing"\n'
_RUN = _F + "seeds = 2\n[overrides]\nn_iterations = 2000\n"


def _spec(name: str, text: str, words: list[str], *argv: str, files=None, run=None) -> Case:
    """A ``sweep s.toml`` case of a spec text (and other ``files``, a begun ``run``, beside
    it)."""
    files = {"s.toml": text, **(files or {})}
    return Case(f"spec: {name}", ["sweep", "s.toml", *argv], words, files, run)


def _train(name: str, preset: str, items: list[str], words: list[str]) -> Case:
    """A ``train PRESET key=value ...`` case."""
    return Case(f"train: {name}", ["train", preset, *items], words)


CASES: list[Case] = [
    # ------------------------------------------------------------ the command line itself
    Case("no command", [], ["command"]),
    Case("unknown command", ["fly"], ["invalid choice", "fly"]),
    Case("unknown platform", ["--platform", "tpu", "list"], ["--platform", "tpu"]),
    Case("list with an extra argument", ["list", "x"], ["unrecognized", "x"]),
    Case("--import of a missing file", ["--import", "nope.py", "list"], ["nope.py", "no such"]),
    Case("--import of a missing module", ["--import", "no_such_mod", "list"], ["no_such_mod"]),
    Case(
        "--import of a file that raises",
        ["--import", "bad.py", "list"],
        ["bad.py", "ZeroDivisionError"],
        {"bad.py": "x = 1 / 0\n"},
    ),
    Case(
        "--import of a file with a syntax error",
        ["--import", "bad.py", "list"],
        ["bad.py", "SyntaxError"],
        {"bad.py": "def (:\n"},
    ),
    Case("--import of a folder", ["--import", "d.py", "list"], ["d.py"], {"d.py/": ""}),
    Case("show of an unknown preset", ["show", "no_such_preset"], ["no_such_preset"]),
    Case("show without a preset", ["show"], ["preset"]),
    # ------------------------------------------------------------ train: flags and --out
    Case("train: unknown preset", ["train", "no_such_preset"], ["no_such_preset"]),
    Case("train: --seeds 0", ["train", "facing", "--seeds", "0"], ["seeds", "0"]),
    Case("train: --seeds -3", ["train", "facing", "--seeds", "-3"], ["seeds", "-3"]),
    Case("train: --seeds abc", ["train", "facing", "--seeds", "abc"], ["--seeds", "abc"]),
    Case("train: --seed -1", ["train", "facing", "--seed", "-1"], ["seed", "-1"]),
    Case(
        "train: --max-chunks 0", ["train", "facing", "--max-chunks", "0"], ["--max-chunks", ">= 1"]
    ),
    Case(
        "train: --max-chunks -5", ["train", "facing", "--max-chunks", "-5"], ["--max-chunks", "-5"]
    ),
    Case("train: --resume without --out", ["train", "facing", "--resume"], ["--resume", "--out"]),
    Case(
        "train: --resume of an empty folder",
        ["train", "facing", "--resume", "--out", "e"],
        ["nothing to resume", "e"],
        {"e/": ""},
    ),
    Case(
        "train: --out holds a sweep",
        ["train", "facing", "--out", "run"],
        ["run", "already holds a sweep"],
        run=_RUN,
    ),
    Case(
        "train: --out under a file",
        ["train", "facing", "--out", "f/run"],
        ["f", "is a file"],
        {"f": "x"},
    ),
    Case(
        "train: --out deep under a file",
        ["train", "facing", "--out", "f/a/b"],
        ["f", "is a file"],
        {"f": "x"},
    ),
    Case(
        "train: --out is a file",
        ["train", "facing", "--out", "f"],
        ["--out f is a file"],
        {"f": "x"},
    ),
    Case("train: --out name too long", ["train", "facing", "--out", "r" * 300], ["255"]),
    # ------------------------------------------------------------ train: key=value syntax
    _train("key=value without a key", "facing", ["=3"], ["key=value", "=3"]),
    _train("key=value without =", "facing", ["n_envs"], ["key=value", "n_envs"]),
    _train("value neither TOML nor JSON", "facing", ["n_envs=[1,"], ["[1,", "TOML"]),
    _train("unknown key", "facing", ["nonsense=1"], ["nonsense", "static keys"]),
    _train("unknown dotted key (facing)", "facing", ["learner.lrr=0.1"], ["learner.lrr", "known"]),
    _train("unknown dotted key (dqn)", "dqn_homing", ["learner.lrr=0.1"], ["learner.lrr", "known"]),
    _train("unknown table key", "dqn_homing", ["foo.bar=1"], ["foo.bar", "static keys"]),
    _train(
        "key both static and table",
        "dqn_homing",
        ["exploration=1", "exploration.x=2"],
        ["exploration"],
    ),
    # ------------------------------------------------------------ train: traced values
    _train(
        "gamma above 1 (dqn)",
        "dqn_homing",
        ["learner.gamma=1.5"],
        ["learner.gamma", "1.5", "[0, 1]"],
    ),
    _train("gamma above 1 (facing)", "facing", ["learner.gamma=1.5"], ["learner.gamma", "[0, 1]"]),
    _train("gamma negative", "facing", ["learner.gamma=-0.1"], ["learner.gamma", "[0, 1]"]),
    _train("gamma not a number", "facing", ["learner.gamma=abc"], ["learner.gamma", "numeric"]),
    _train("gamma nan", "facing", ["learner.gamma=nan"], ["learner.gamma", "finite"]),
    _train("gamma inf", "facing", ["learner.gamma=inf"], ["learner.gamma", "finite"]),
    _train("gamma a list", "facing", ["learner.gamma=[0.9, 0.8]"], ["learner.gamma", "shape"]),
    _train("gamma a table", "facing", ["learner.gamma={a = 1}"], ["learner.gamma"]),
    _train("gamma a boolean", "facing", ["learner.gamma=true"], ["learner.gamma", "numeric"]),
    _train(
        "eps_end above 1",
        "dqn_homing",
        ["exploration.eps_end=2"],
        ["exploration.eps_end", "[0, 1]"],
    ),
    _train(
        "eps_start negative",
        "dqn_homing",
        ["exploration.eps_start=-0.1"],
        ["exploration.eps_start", "[0, 1]"],
    ),
    _train("DSOM rate negative", "facing", ["learner.eps_d=-1"], ["learner.eps_d", ">= 0"]),
    _train("Q rate negative", "facing", ["learner.eps_l=-0.5"], ["learner.eps_l", ">= 0"]),
    _train("sigma negative", "facing", ["learner.sigma=-0.15"], ["learner.sigma", "> 0"]),
    _train(
        "integer leaf fractional",
        "dqn_homing",
        ["learner.target_period=1.5"],
        ["learner.target_period", "integer"],
    ),
    _train(
        "integer leaf 0",
        "dqn_homing",
        ["learner.target_period=0"],
        ["learner.target_period", "> 0"],
    ),
    _train("inert key", "facing", ["learner.eps_pi=0.3"], ["learner.eps_pi", "does not act"]),
    _train(
        "inert key by a static one",
        "dqn_homing",
        ["learner.lr=1e-3"],
        ["learner.lr", "does not act"],
    ),
    _train(
        "target radius negative",
        "dqn_homing",
        ["task.target_radius_m=-1"],
        ["task.target_radius_m", "> 0"],
    ),
    _train(
        "drive noise negative",
        "dqn_homing",
        ["task.drive.noise_w=-0.1"],
        ["task.drive.noise_w", ">= 0"],
    ),
    # ------------------------------------------------------------ train: static values
    _train("n_envs 0", "dqn_homing", ["n_envs=0"], ["n_envs", ">= 1"]),
    _train("n_envs negative", "dqn_homing", ["n_envs=-4"], ["n_envs", "-4"]),
    _train("n_envs fractional", "dqn_homing", ["n_envs=2.5"], ["n_envs", "2.5"]),
    _train("n_envs a word", "dqn_homing", ["n_envs=abc"], ["n_envs", "abc"]),
    _train("batch_size 0", "dqn_homing", ["batch_size=0"], ["batch_size", ">= 1"]),
    _train("replay_size 0", "dqn_homing", ["replay_size=0"], ["replay_size", ">= 1"]),
    _train("max_steps 0", "dqn_homing", ["max_steps=0"], ["max_steps", ">= 1"]),
    _train("n_chunks 0", "dqn_homing", ["n_chunks=0"], ["n_chunks", ">= 1"]),
    _train("steps_per_chunk 0", "dqn_homing", ["steps_per_chunk=0"], ["steps_per_chunk", ">= 1"]),
    _train(
        "updates_per_step negative",
        "dqn_homing",
        ["updates_per_step=-1"],
        ["updates_per_step", ">= 0"],
    ),
    _train("n_step 0", "dqn_homing", ["n_step=0"], ["n_step", ">= 1"]),
    _train("stack negative", "dqn_homing", ["stack=-2"], ["stack", "-2"]),
    _train("eval_episodes 0", "dqn_homing", ["eval_episodes=0"], ["eval_episodes", ">= 1"]),
    _train("max_grad_norm negative", "dqn_homing", ["max_grad_norm=-1"], ["max_grad_norm", "> 0"]),
    _train(
        "learning_starts unreachable",
        "dqn_homing",
        ["learning_starts=1e9"],
        ["learning_starts", "1000000000"],
    ),
    _train(
        "learning_starts negative", "dqn_homing", ["learning_starts=-1"], ["learning_starts", "-1"]
    ),
    _train("boolean key given 3", "dqn_homing", ["double_dqn=3"], ["double_dqn", "true or false"]),
    _train(
        "boolean key given a word",
        "dqn_homing",
        ["adaptive_lr=yes"],
        ["adaptive_lr", "true or false"],
    ),
    _train("unknown reward", "dqn_homing", ["reward=no_such_reward"], ["no_such_reward"]),
    _train("unknown scene", "dqn_homing", ["scene=no_such_scene"], ["no_such_scene"]),
    _train("unknown observation", "dqn_homing", ["obs=no_such_obs"], ["no_such_obs"]),
    _train("unknown network", "dqn_homing", ["network=no_such_net"], ["no_such_net"]),
    _train("unknown action set", "dqn_homing", ["action_set=no_such_set"], ["no_such_set"]),
    _train("unknown loss", "dqn_homing", ["loss=no_such_loss"], ["no_such_loss"]),
    _train("unknown target update", "dqn_homing", ["target_update=no_such"], ["no_such"]),
    _train("unknown network_kwargs entry", "dqn_homing", ["network_kwargs={bogus = 1}"], ["bogus"]),
    _train("unknown learner", "facing", ["learner=no_such_learner"], ["no_such_learner"]),
    _train("unknown regime", "facing", ["regime=no_such_regime"], ["no_such_regime"]),
    _train("unknown simulator", "facing", ["sim=no_such_sim"], ["no_such_sim"]),
    _train("unknown sample source", "facing", ["samples=no_such_src"], ["no_such_src"]),
    _train("unknown perception", "facing", ["perception=no_such"], ["no_such"]),
    _train("unknown calibration", "facing", ["calibration=no_such_cal"], ["no_such_cal"]),
    _train("stripes 4", "facing", ["stripes=4"], ["stripes", "4"]),
    _train("eval_every 0", "facing", ["eval_every=0"], ["eval_every", ">= 1"]),
    _train("max_moves 0", "facing", ["max_moves=0"], ["max_moves", ">= 1"]),
    _train("n_iterations not a multiple", "facing", ["n_iterations=1500"], ["n_iterations"]),
    _train("table step negative", "facing", ["table_step_deg=-1"], ["table_step_deg", "> 0"]),
    _train("generic: unknown task", "generic", ["task.name=no_such_task"], ["no_such_task"]),
    _train("generic: unknown learner", "generic", ["learner.name=no_such_lrn"], ["no_such_lrn"]),
    # ------------------------------------------------------------ sweep: the spec file
    Case("spec: missing file", ["sweep", "nope.toml"], ["nope.toml", "not found"]),
    Case("spec: a folder", ["sweep", "d.toml"], ["d.toml", "not a file"], {"d.toml/": ""}),
    Case("spec: broken TOML", ["sweep", "s.toml"], ["s.toml", "TOML"], {"s.toml": "name = [\n"}),
    Case(
        "spec: not text", ["sweep", "s.toml"], ["s.toml", "not text"], {"s.toml": b"\xff\xfe\x00"}
    ),
    _spec("empty", "", ["preset"]),
    _spec("unknown top-level key", _F + "seedz = 3\n", ["seedz", "known"]),
    _spec("unknown preset", 'preset = "no_such_preset"\n', ["no_such_preset"]),
    _spec("preset not a string", "preset = 3\n", ["preset", "3"]),
    _spec("name not a string", 'name = 3\npreset = "facing"\n', ["name", "string"]),
    _spec(
        "name too long",
        f'name = "{"n" * 300}"\npreset = "facing"\n',
        ["spec name", "100 characters"],
    ),
    _spec(
        "name escapes runs/",
        'name = "../escaped"\npreset = "facing"\n',
        ["spec name", "'../escaped'"],
    ),
    _spec("name with a slash", 'name = "a/b"\npreset = "facing"\n', ["spec name", "'a/b'"]),
    _spec("seeds 0", _F + "seeds = 0\n", ["seeds", ">= 1"]),
    _spec("seeds a string", _F + 'seeds = "4"\n', ["seeds", "'4'"]),
    _spec("seeds fractional", _F + "seeds = 2.5\n", ["seeds", "2.5"]),
    _spec("seeds a boolean", _F + "seeds = true\n", ["seeds", "True"]),
    _spec("seed negative", _F + "seed = -1\n", ["seed", ">= 0"]),
    _spec("seed a string", _F + 'seed = "x"\n', ["seed", "'x'"]),
    _spec("max_batch 0", _F + "max_batch = 0\n", ["max_batch", ">= 1"]),
    _spec("max_batch a word", _F + 'max_batch = "big"\n', ["max_batch", "'big'"]),
    _spec("vmap_width 0", _F + "vmap_width = 0\n", ["vmap_width", ">= 1"]),
    _spec("vmap_width a string", _F + 'vmap_width = "1"\n', ["vmap_width", "'1'"]),
    _spec("checkpoint_every 0", _F + "checkpoint_every = 0\n", ["checkpoint_every", ">= 1"]),
    _spec(
        "replay_checkpoint_every negative",
        _F + "replay_checkpoint_every = -1\n",
        ["replay_checkpoint_every", ">= 0"],
    ),
    _spec(
        "replay_checkpoint_every fractional",
        _F + "replay_checkpoint_every = 1.5\n",
        ["replay_checkpoint_every", "1.5"],
    ),
    _spec("primary_metric not a string", _F + "primary_metric = 3\n", ["primary_metric"]),
    _spec(
        "primary_metric unknown", _F + 'primary_metric = "no/such"\n', ["no/such", "primary metric"]
    ),
    _spec("imports a string", _F + 'imports = "x.py"\n', ["imports", "list"]),
    _spec("imports of a missing file", _F + 'imports = ["missing.py"]\n', ["missing.py"]),
    _spec("imports of numbers", _F + "imports = [3]\n", ["imports"]),
    _spec(
        "imports of a file that raises",
        _F + 'imports = ["bad.py"]\n',
        ["bad.py", "ZeroDivisionError"],
        files={"bad.py": "x = 1 / 0\n"},
    ),
    _spec("init_from missing", _F + 'init_from = "nowhere"\n', ["init_from", "nowhere"]),
    _spec("init_from a number", _F + "init_from = 3\n", ["init_from", "3"]),
    _spec("init_from empty", _F + 'init_from = ""\n', ["init_from", "''"]),
    _spec(
        "init_from a folder without a run",
        _F + 'init_from = "e"\n',
        ["init_from", "e"],
        files={"e/": ""},
    ),
    _spec(
        "init_from a damaged model file",
        _DQN + 'init_from = "m.msgpack"\n',
        ["init_from", "m.msgpack", "not a model"],
        files={"m.msgpack": b"junk\x00\xff"},
    ),
    _spec(
        "init_from for a learner without params",
        _F + 'init_from = "m.msgpack"\n',
        ["init_from", "cannot load params"],
        files={"m.msgpack": b"junk"},
    ),
    _spec(
        "init_from a run without learners",
        _F + 'init_from = "run"\n',
        ["init_from", "no learner saved"],
        run=_RUN,
    ),
    _spec("tensorboard a word", _F + 'tensorboard = "yes"\n', ["tensorboard", "'yes'"]),
    _spec("tensorboard a number", _F + "tensorboard = 1\n", ["tensorboard", "true or false"]),
    _spec("max_groups 0", _F + "max_groups = 0\n", ["max_groups", ">= 1"]),
    _spec(
        "more groups than max_groups",
        _F + "max_groups = 1\n[axes.grid]\nn_envs = [1, 2]\n",
        ["max_groups = 1", "--yes"],
    ),
    _spec("overrides not a table", _F + "overrides = 3\n", ["overrides", "table"]),
    _spec("overrides unknown key", _F + "[overrides]\nnonsense = 1\n", ["nonsense"]),
    _spec(
        "overrides gamma 1.5",
        _F + '[overrides]\n"learner.gamma" = 1.5\n',
        ["learner.gamma", "[0, 1]"],
    ),
    _spec("overrides static 0", _DQN + "[overrides]\nn_envs = 0\n", ["n_envs", ">= 1"]),
    _spec(
        "[overrides] key also on an axis",
        _DQN + '[overrides]\n"learner.gamma" = 0.9\n[axes.grid]\n"learner.gamma" = [0.8]\n',
        ["learner.gamma", "[overrides]", "axes"],
    ),
    _spec("axes not a table", _F + "axes = 3\n", ["axes", "table"]),
    _spec("unknown axes kind", _F + "[axes.lines]\nx = [1]\n", ["lines", "known"]),
    _spec("axes.grid not a table", _F + "[axes]\ngrid = 3\n", ["axes.grid", "table"]),
    _spec(
        "grid axis not a list",
        _F + '[axes.grid]\n"learner.gamma" = 0.9\n',
        ["learner.gamma", "non-empty list"],
    ),
    _spec(
        "grid axis empty",
        _F + '[axes.grid]\n"learner.gamma" = []\n',
        ["learner.gamma", "non-empty list"],
    ),
    _spec("grid axis unknown key", _F + "[axes.grid]\nnonsense = [1, 2]\n", ["nonsense"]),
    _spec(
        "grid value out of range",
        _F + '[axes.grid]\n"learner.gamma" = [0.9, 1.5]\n',
        ["learner.gamma", "[0, 1]", "config 1"],
    ),
    _spec("grid static value bad", _DQN + "[axes.grid]\nn_envs = [4, 0]\n", ["n_envs", ">= 1"]),
    _spec(
        "grid of an inert key",
        _F + '[axes.grid]\n"learner.eps_pi" = [0.1, 0.2]\n',
        ["learner.eps_pi", "does not act"],
    ),
    _spec("axes.cases not a list", _F + "[axes]\ncases = 3\n", ["axes.cases"]),
    _spec("axes.cases an empty table", _F + "[[axes.cases]]\n", ["axes.cases", "non-empty"]),
    _spec("axes.cases unknown key", _F + "[[axes.cases]]\nnonsense = 1\n", ["nonsense"]),
    _spec(
        "axes.cases value out of range",
        _F + '[[axes.cases]]\n"learner.gamma" = 7\n',
        ["learner.gamma", "[0, 1]"],
    ),
    _spec("axes.random not a table", _F + "[axes]\nrandom = 3\n", ["axes.random", "table"]),
    _spec("axes.random count without keys", _F + "[axes.random]\ncount = 4\n", ["count", "keys"]),
    _spec(
        "axes.random count 0",
        _F + '[axes.random]\ncount = 0\n"learner.gamma" = {uniform = [0.5, 0.9]}\n',
        ["count", ">= 1"],
    ),
    _spec(
        "axes.random key not a table",
        _F + '[axes.random]\n"learner.gamma" = 0.9\n',
        ["learner.gamma", "uniform"],
    ),
    _spec(
        "axes.random unknown distribution",
        _F + '[axes.random]\n"learner.gamma" = {normal = [0.5, 0.9]}\n',
        ["learner.gamma"],
    ),
    _spec(
        "axes.random lo above hi",
        _F + '[axes.random]\n"learner.gamma" = {uniform = [0.9, 0.5]}\n',
        ["learner.gamma", "lo < hi"],
    ),
    _spec(
        "axes.random log_uniform from 0",
        _F + '[axes.random]\n"learner.eps_d" = {log_uniform = [0, 0.5]}\n',
        ["learner.eps_d", "lo > 0"],
    ),
    _spec(
        "axes.random range of three",
        _F + '[axes.random]\n"learner.gamma" = {uniform = [0, 1, 2]}\n',
        ["learner.gamma", "[lo, hi]"],
    ),
    _spec(
        "axes.random range of words",
        _F + '[axes.random]\n"learner.gamma" = {uniform = ["a", "b"]}\n',
        ["learner.gamma"],
    ),
    _spec(
        "axes.random draws out of range",
        _F + '[axes.random]\ncount = 2\n"learner.gamma" = {uniform = [0.5, 3]}\n',
        ["learner.gamma", "[0, 1]"],
    ),
    _spec(
        "a key on grid and random axes",
        _F + '[axes.grid]\n"learner.gamma" = [0.9]\n'
        '[axes.random]\n"learner.gamma" = {uniform = [0.5, 0.9]}\n',
        ["learner.gamma", "both"],
    ),
    _spec(
        "CLI override on a grid axis",
        _DQN + '[axes.grid]\n"learner.gamma" = [0.9, 0.8]\n',
        ["learner.gamma", "axes"],
        "learner.gamma=0.5",
    ),
    _spec(
        "CLI override on a cases axis",
        _F + '[[axes.cases]]\n"learner.n_b" = 0.0\n[[axes.cases]]\n"learner.n_b" = 5000.0\n',
        ["learner.n_b", "axes"],
        "learner.n_b=1",
    ),
    _spec("CLI override bad value", _F, ["learner.gamma", "[0, 1]"], "learner.gamma=2"),
    _spec("--max-chunks 0", _F, ["--max-chunks", ">= 1"], "--max-chunks", "0"),
    _spec("--out is a file", _F, ["--out", "s.toml", "is a file"], "--out", "s.toml"),
    _spec("--out under a file", _F, ["s.toml", "is a file"], "--out", "s.toml/run"),
    _spec("--resume without a run", _F, ["nothing to resume"], "--resume", "--out", "e"),
    # ------------------------------------------------------------ eval
    Case("eval: missing dir", ["eval", "nowhere"], ["nowhere"]),
    Case("eval: a file", ["eval", "f"], ["f", "run directory"], {"f": "x"}),
    Case("eval: a folder without a run", ["eval", "e"], ["e", "spec.toml"], {"e/": ""}),
    Case(
        "eval: damaged spec.toml",
        ["eval", "run"],
        ["spec.toml"],
        {"run/spec.toml": "name = [\n", "run/configs.json": "{}"},
    ),
    Case(
        "eval: spec.toml a folder",
        ["eval", "run"],
        ["spec.toml"],
        {"run/spec.toml/": "", "run/configs.json": "{}"},
    ),
    Case(
        "eval: spec.toml of another preset",
        ["eval", "run"],
        ["no_such_preset"],
        {"run/spec.toml": 'name = "x"\npreset = "no_such_preset"\n'},
        run=_RUN,
    ),
    Case(
        "eval: configs.json missing",
        ["eval", "run"],
        ["configs.json", "missing"],
        {"run/configs.json": None},
        run=_RUN,
    ),
    Case(
        "eval: configs.json damaged",
        ["eval", "run"],
        ["configs.json", "damaged"],
        {"run/configs.json": '{"configs": ['},
        run=_RUN,
    ),
    Case(
        "eval: configs.json empty object",
        ["eval", "run"],
        ["configs.json"],
        {"run/configs.json": "{}"},
        run=_RUN,
    ),
    Case(
        "eval: configs.json a folder",
        ["eval", "run"],
        ["configs.json"],
        {"run/configs.json": None, "run/configs.json/": ""},
        run=_RUN,
    ),
    Case(
        "eval: configs.json not text",
        ["eval", "run"],
        ["configs.json"],
        {"run/configs.json": b"\xff\xfe\x00\x01"},
        run=_RUN,
    ),
    Case("eval: a run without learners", ["eval", "run"], ["run", "no learner"], run=_RUN),
    Case(
        "eval: damaged batch record",
        ["eval", "run"],
        ["g000_b000.msgpack"],
        {"run/ckpt/g000_b000.msgpack": b"\x00garbage"},
        run=_RUN,
    ),
    Case(
        "eval: damaged learner file",
        ["eval", "run"],
        ["g000_b000_c0001.msgpack"],
        {"run/learner/g000_b000_c0001.msgpack": b"\x00garbage"},
        run=_RUN,
        learner=True,
    ),
    Case(
        "eval: learner file missing",
        ["eval", "run"],
        ["g000_b000_c0001.msgpack"],
        {"run/learner/g000_b000_c0001.msgpack": None},
        run=_RUN,
        learner=True,
    ),
    Case(
        "eval: learner file a folder",
        ["eval", "run"],
        ["g000_b000_c0001.msgpack"],
        {"run/learner/g000_b000_c0001.msgpack": None, "run/learner/g000_b000_c0001.msgpack/": ""},
        run=_RUN,
        learner=True,
    ),
    Case(
        "eval: unknown override",
        ["eval", "run", "nonsense=1"],
        ["nonsense"],
        run=_RUN,
        learner=True,
    ),
    Case(
        "eval: override out of range",
        ["eval", "run", "learner.gamma=1.5"],
        ["learner.gamma", "[0, 1]"],
        run=_RUN,
        learner=True,
    ),
    Case(
        "eval: --out a folder",
        ["eval", "run", "--out", "d"],
        ["--out", "d", "folder"],
        {"d/": ""},
        run=_RUN,
        learner=True,
    ),
    Case(
        "eval: --out under a file",
        ["eval", "run", "--out", "f/e.json"],
        ["f", "is a file"],
        {"f": "x"},
        run=_RUN,
        learner=True,
    ),
    Case("eval: --seed abc", ["eval", "run", "--seed", "abc"], ["--seed", "abc"]),
    # ------------------------------------------------------------ nothing lost, round 3
    Case(
        "eval: --out over the run's spec.toml",
        ["eval", "run", "--out", "run/spec.toml"],
        ["run/spec.toml", "file of the run"],
        run=_RUN,
        learner=True,
    ),
    Case(
        "eval: --out over the run's configs.json",
        ["eval", "run", "--out", "run/configs.json"],
        ["run/configs.json", "file of the run"],
        run=_RUN,
        learner=True,
    ),
    Case(
        "eval: --out over a checkpoint",
        ["eval", "run", "--out", "run/ckpt/g000_b000.msgpack"],
        ["g000_b000.msgpack", "file of the run"],
        run=_RUN,
        learner=True,
    ),
    Case(
        "eval: a half-finished run",
        ["eval", "run"],
        ["has not finished", "--partial"],
        run=_RUN.replace("seeds = 2", "seeds = 2\nmax_batch = 4").replace(
            "n_iterations = 2000", "n_iterations = 4000"
        ),
        learner=True,
    ),
    _spec(
        "resume into a ckpt that is a file",
        _RUN,
        ["ckpt is a file"],
        "--out",
        "run",
        "--resume",
        files={"run/ckpt": "x"},
        run=_RUN,
    ),
    _spec(
        "resume with a changed override",
        _RUN,
        ["spec differs", "overrides.learner.gamma"],
        "learner.gamma=0.5",
        "--out",
        "run",
        "--resume",
        run=_RUN,
    ),
    _spec("empty cases axis", _F + "[axes]\ncases = []\n", ["axes.cases", "empty list"]),
    Case(
        "--import of a bare @register_reward",
        ["--import", "r.py", "list"],
        ["register_reward needs a name"],
        {"r.py": "import homing_jax as hj\n@hj.register_reward\ndef r(x, h):\n    return 0\n"},
    ),
    Case(
        "--import of a reward reading no field",
        ["--import", "r.py", "list"],
        ["reads names 'nope'"],
        {
            "r.py": "import homing_jax as hj\n"
            "@hj.register_reward('r', reads=('nope',))\n"
            "def r(x, h):\n    return 0\n"
        },
    ),
    Case(
        "--import of a reward that is no function",
        ["--import", "r.py", "list"],
        ["reward 'r'", "a Python int"],
        {"r.py": "import homing_jax as hj\nhj.register_reward('r')(42)\n"},
    ),
    _train(
        "a plan that cannot fit",
        "dqn_homing",
        ["replay_size=1e10"],
        ["does not fit", "replay_size", "--yes"],
    ),
    # ------------------------------------------------------------ video
    Case("video: missing dir", ["video", "nowhere"], ["nowhere"]),
    Case("video: --episodes 0", ["video", "nowhere", "--episodes", "0"], ["--episodes", ">= 1"]),
    Case("video: --episodes -1", ["video", "nowhere", "--episodes", "-1"], ["--episodes", "-1"]),
    Case("video: --fps 0", ["video", "run", "--fps", "0"], ["--fps", "> 0"], run=_RUN),
    Case(
        "video: --max-moves 0",
        ["video", "run", "--max-moves", "0"],
        ["--max-moves", ">= 1"],
        run=_RUN,
    ),
    Case(
        "video: --config 99",
        ["video", "run", "--config", "99"],
        ["no config 99"],
        run=_RUN,
        learner=True,
    ),
    Case("video: --seed 99", ["video", "run", "--seed", "99"], ["seed 99"], run=_RUN, learner=True),
    Case("video: a run without learners", ["video", "run"], ["run", "no learner"], run=_RUN),
    Case(
        "video: damaged learner file",
        ["video", "run"],
        ["g000_b000_c0001.msgpack"],
        {"run/learner/g000_b000_c0001.msgpack": b"\x00garbage"},
        run=_RUN,
        learner=True,
    ),
    Case(
        "video: --out under a file",
        ["video", "run", "--out", "f/e.gif"],
        ["f", "is a file"],
        {"f": "x"},
        run=_RUN,
        learner=True,
    ),
    Case(
        "video: --out a folder",
        ["video", "run", "--out", "d"],
        ["--out", "d", "folder"],
        {"d/": ""},
        run=_RUN,
        learner=True,
    ),
    # ------------------------------------------------------------ render, rollout, bench
    Case("render: unknown scene", ["render", "no_such_room"], ["no_such_room"]),
    Case(
        "render: pose outside the floor",
        ["render", "room8", "--pose", "100", "100", "0"],
        ["--pose", "outside", "room8"],
    ),
    Case("render: pose nan", ["render", "room8", "--pose", "nan", "0", "0"], ["--pose"]),
    Case("render: pose of two numbers", ["render", "room8", "--pose", "1", "1"], ["--pose"]),
    Case("render: --width 0", ["render", "room8", "--width", "0"], ["--width", ">= 1"]),
    Case("render: --height -1", ["render", "room8", "--height", "-1"], ["--height", ">= 1"]),
    Case(
        "render: --out under a file",
        ["render", "room8", "--out", "f/v.png"],
        ["f", "is a file"],
        {"f": "x"},
    ),
    Case(
        "render: --out a folder",
        ["render", "room8", "--out", "d"],
        ["--out", "d", "folder"],
        {"d/": ""},
    ),
    Case("rollout: --n-envs 0", ["rollout", "--n-envs", "0"], ["--n-envs"]),
    Case("rollout: --steps 0", ["rollout", "--steps", "0"], ["--steps", ">= 1"]),
    Case("rollout: --max-steps -1", ["rollout", "--max-steps", "-1"], ["--max-steps", ">= 1"]),
    Case("rollout: unknown scene", ["rollout", "--scene", "no_such_room"], ["no_such_room"]),
    Case("rollout: unknown reward", ["rollout", "--reward", "no_such_reward"], ["no_such_reward"]),
    Case(
        "rollout: --out a file", ["rollout", "--out", "f"], ["--out", "f", "is a file"], {"f": "x"}
    ),
    Case(
        "rollout: --out under a file", ["rollout", "--out", "f/o"], ["f", "is a file"], {"f": "x"}
    ),
    Case("bench: unknown benchmark", ["bench", "no_such_bench"], ["no_such_bench", "known"]),
    Case("bench: missing --dir", ["bench", "--dir", "nowhere", "x"], ["nowhere"]),
]
_BY_NAME = {c.name: c for c in CASES}
assert len(_BY_NAME) == len(CASES), "case names must be distinct"

_TEMPLATES: dict[tuple[str, bool], Path] = {}


def _begun_run(spec_text: str, learner: bool) -> Path:
    """A run directory of ``spec_text`` as ``sweep`` leaves it before its first chunk (and with
    ``learner``, after one committed chunk of zero learners); built once per harness run."""
    key = (spec_text, learner)
    if key in _TEMPLATES:
        return _TEMPLATES[key]
    import jax
    import numpy as np

    from homing_jax.io.console import import_mjx_quietly

    import_mjx_quietly()
    from homing_jax.engine.batching import stack_inputs
    from homing_jax.io.run_store import RunStore
    from homing_jax.launch.sweep_plan import plan
    from homing_jax.launch.sweep_spec import parse_spec

    root = Path(tempfile.mkdtemp(prefix="bad_inputs_run_")) / "run"
    spec = parse_spec(tomllib.loads(spec_text))
    groups, records = plan(spec)
    store = RunStore(root)
    store.begin(spec.to_dict(), records, spec.seeds, resume=False)
    if learner:
        g = groups[0]
        runs = [(c, s) for c in g.config_ids for s in range(spec.seeds)]
        keys, hyper = stack_inputs(g, runs, spec.seed)
        tr = g.trainer
        shapes = jax.eval_shape(jax.vmap(lambda k, h: tr.learner_state(tr.init(k, h))), keys, hyper)
        state = jax.tree.map(lambda s: np.zeros(s.shape, s.dtype), shapes)
        files = [store.save_learner(g.index, 0, 1, state, runs)]
        store.save_batch(g.index, 0, {}, {}, 1, runs, files)
    store.close()  # the run directory's lock: a begun run's writer has gone
    _TEMPLATES[key] = root
    return root


def prepare(case: Case, root: Path) -> None:
    """Create the files ``case`` starts from under ``root``."""
    if case.run is not None:
        shutil.copytree(_begun_run(case.run, case.learner), root / "run")
    for rel, text in case.files.items():
        path = root / rel
        if text is None:
            shutil.rmtree(path) if path.is_dir() else path.unlink()
        elif rel.endswith("/"):
            path.mkdir(parents=True, exist_ok=True)
        else:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(text if isinstance(text, bytes) else text.encode())


def listing(root: Path) -> list[str]:
    """Every path under ``root``, relative, sorted: what a case may not change."""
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


def run_case(case: Case, root: Path, timeout: float = 120) -> tuple[str | None, float, str]:
    """Run one case in a child process under ``root``: ``(why it failed or None, seconds,
    the error line)``; a case still running after ``timeout`` seconds was not refused."""
    prepare(case, root)
    before = listing(root)
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])}
    t0 = time.perf_counter()
    try:
        p = subprocess.run([sys.executable, "-m", "homing_jax.cli", *case.argv], cwd=root,
                           env=env, capture_output=True, text=True, timeout=timeout)  # fmt: skip
    except subprocess.TimeoutExpired:
        return f"still running after {timeout:g} s (accepted?)", time.perf_counter() - t0, ""
    last = (p.stderr.strip().splitlines() or [""])[-1]
    why = check(p.returncode, p.stderr, before, listing(root), case.words)
    return why, time.perf_counter() - t0, last


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-k", default="", help="only cases whose name contains this")
    ap.add_argument("-j", type=int, default=1, help="child processes at a time")
    ap.add_argument("-v", action="store_true", help="print every case's error line")
    ap.add_argument("-t", type=float, default=120, help="seconds a case may run (default 120)")
    args = ap.parse_args()
    cases = [c for c in CASES if args.k in c.name]
    for c in cases:  # built before the threads start (a template is shared)
        if c.run is not None:
            _begun_run(c.run, c.learner)

    def one(case: Case):
        with tempfile.TemporaryDirectory() as d:
            return case, *run_case(case, Path(d), args.t)

    failed = {}
    with ThreadPoolExecutor(max(1, args.j)) as pool:
        for case, why, s, last in pool.map(one, cases):
            tail = "" if why is None else f": {why}"
            print(f"{'ok  ' if why is None else 'FAIL'} {case.name} ({s:.1f} s){tail}", flush=True)
            if args.v and why is None:
                print(f"     {last}")
            if why is not None:
                failed[case.name] = why
    print(json.dumps({"cases": len(cases), "passed": len(cases) - len(failed),
                      "failed": len(failed), "failed_cases": sorted(failed)}))  # fmt: skip
    for d in {p.parent for p in _TEMPLATES.values()}:
        shutil.rmtree(d, ignore_errors=True)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
