"""The README's Python blocks run as written (cheap ones here; the generic-preset block runs in
``test_generic_preset.py``)."""

from __future__ import annotations

import re
import runpy
from pathlib import Path

import jax
import numpy as np

import homing_jax as hj
from homing_jax.rewards import list_rewards

README = Path(__file__).resolve().parents[1] / "README.md"


def _block(first_line: str) -> str:
    for body in re.findall(r"```python\n(.*?)```", README.read_text(), re.S):
        if body.startswith(first_line):
            return body
    raise AssertionError(f"README has no python block starting with {first_line!r}")


def test_the_reward_file_only_registers_when_imported(tmp_path, monkeypatch):
    path = tmp_path / "my_rewards.py"
    path.write_text(_block("# my_rewards.py"))

    def no_training(*args, **kw):
        raise AssertionError("importing my_rewards.py trained")

    monkeypatch.setattr(hj, "train", no_training)
    runpy.run_path(str(path), run_name="my_rewards")  # what --import and imports = [...] do
    assert "closer" in list_rewards()


def test_the_env_snippet_runs_jitted(homing_env):
    code = _block("import jax\n\nhyper, model")
    assert "jax.jit(env.reset)" in code and "jax.jit(env.step)" in code
    scope = {"env": homing_env}  # room8, obs="state": the README's camera env, cheaper
    exec(code, scope)
    ts = scope["ts"]
    assert np.isfinite(float(ts.reward)) and not bool(ts.first)
    assert isinstance(scope["step"], type(jax.jit(lambda x: x)))


def test_the_weighted_reward_block_makes_its_weights_keys(tmp_path):
    from homing_jax.launch import overrides

    # the imports of the reward file above it (its own reward is registered by the test above)
    code = "import jax.numpy as jnp\nimport homing_jax as hj\n" + _block("from flax import struct")
    (tmp_path / "weighted.py").write_text(code)
    runpy.run_path(str(tmp_path / "weighted.py"), run_name="weighted_rewards")
    assert "closer_weighted" in list_rewards()
    ov = {"obs": "state", "reward": "closer_weighted", "task.reward.gain": 2.0}
    _, hyper, _, _ = overrides.resolve("dqn_homing", ov)
    assert float(hyper.task.reward.gain) == 2.0 and float(hyper.task.reward.crash) == -1.0
