"""Live TensorBoard metrics of a sweep: a tiny sweep writes event files that read back right."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("tensorboardX")

import test_sweep  # noqa: E402,F401  (registers the toy preset)

from homing_jax.io import live  # noqa: E402
from homing_jax.launch import sweep  # noqa: E402

SPEC = {"name": "live", "preset": "toy", "seeds": 3, "axes": {"grid": {"lr": [0.1, 0.5]}}}


@pytest.mark.parametrize("how", ["spec", "env"])
def test_sweep_writes_tensorboard_events(tmp_path, monkeypatch, how):
    monkeypatch.delenv(live.ENV_FLAG, raising=False)
    if how == "env":
        monkeypatch.setenv(live.ENV_FLAG, "1")
    spec = {**SPEC, "tensorboard": True} if how == "spec" else SPEC
    res = sweep.run_sweep(spec, tmp_path / "run", quiet=True)
    for cid in (0, 1):
        d = live.config_dir(tmp_path / "run", cid)
        assert list(d.glob("events.out.tfevents.*")), f"no event file in {d}"
        got = live.read_scalars(d)
        score = res.metrics[cid]["eval/score"]  # [3 seeds, 6 points]
        for stat, fn in (("mean", np.mean), ("min", np.min), ("max", np.max)):
            steps, values = zip(*got[f"eval/score/{stat}"], strict=True)
            assert list(steps) == list(range(score.shape[1]))
            np.testing.assert_allclose(values, fn(score, 0), rtol=1e-6)
        assert "env_steps_per_s" in got and all(v > 0 for _, v in got["env_steps_per_s"])


def test_off_by_default(tmp_path, monkeypatch):
    monkeypatch.delenv(live.ENV_FLAG, raising=False)
    sweep.run_sweep({**SPEC, "seeds": 1}, tmp_path / "run", quiet=True)
    assert not (tmp_path / "run" / live.SUBDIR).exists()


def test_by_config_drops_padding_and_groups_seeds(tmp_path):
    lm = live.LiveMetrics(tmp_path, "x", lanes=[4, 4, 7])
    m = {"x": np.arange(8.0).reshape(4, 2)}  # 3 real lanes + 1 pad
    by = lm.by_config(m)
    np.testing.assert_array_equal(by[4]["x"], [[0, 1], [2, 3]])
    np.testing.assert_array_equal(by[7]["x"], [[4, 5]])
    lm.add(0, by)
    lm.close()
    assert live.read_scalars(live.config_dir(tmp_path, 7))["x/mean"] == [(0, 4.0), (1, 5.0)]


def test_tensorboard_itself_reads_the_files(tmp_path):
    ea_mod = pytest.importorskip("tensorboard.backend.event_processing.event_accumulator")
    lm = live.LiveMetrics(tmp_path, "success_rate", lanes=[0, 0])
    lm.add(0, {0: {"success_rate": np.array([[0.1, 0.2], [0.3, 0.6]])}})
    lm.close()
    ea = ea_mod.EventAccumulator(str(live.config_dir(tmp_path, 0)))
    ea.Reload()
    got = [(e.step, e.value) for e in ea.Scalars("success_rate/mean")]
    assert [s for s, _ in got] == [0, 1]
    np.testing.assert_allclose([v for _, v in got], [0.2, 0.4], rtol=1e-6)
