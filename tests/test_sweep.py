"""Sweep launcher: grouping, resume, sharding, divergence masking and input validation.

Everything runs on a toy bandit trainer defined here (a traced learning rate and epsilon, a
static number of arms), so these tests depend on no real experiment and compile in well
under a second each.
"""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import subprocess
import sys
import threading
import time
import types
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from flax import struct

from homing_jax.launch import presets, sweep
from homing_jax.launch.inflight import InFlight
from homing_jax.rewards.inputs import RewardInputs
from homing_jax.rewards.registry import get_reward


@struct.dataclass
class ToyHyper:
    lr: float = 0.2
    eps: float = 0.2


@dataclasses.dataclass(frozen=True)
class ToyStatic:
    n_arms: int = 3
    n_chunks: int = 3
    iterations_per_chunk: int = 8
    evals_per_chunk: int = 2
    batch_size: int = 4
    buffer_size: int = 16
    reward: str = ""
    sleep_s: float = 0.0  # host-side pause per chunk, so a test can kill between chunks


def _inputs(arm, n_arms, t) -> RewardInputs:
    z = jnp.zeros((), jnp.float32)
    return RewardInputs(
        pose=jnp.zeros(3), velocity=jnp.zeros(2), target_xy=jnp.zeros(2),
        target_distance_m=z, prev_target_distance_m=z, target_bearing_rad=z,
        in_sight=jnp.bool_(False), lidar=jnp.zeros(0), collision=jnp.bool_(False),
        reached=arm == n_arms - 1, step=t, action=arm,
    )  # fmt: skip


class ToyTrainer:
    """Epsilon-greedy bandit; arm i pays i / n_arms plus noise (plus a registered reward)."""

    name = "toy"
    primary_metric = "eval/score"

    def __init__(self, static: ToyStatic):
        self.static = static
        self.n_chunks = static.n_chunks
        self.iterations_per_chunk = static.iterations_per_chunk
        self.means = jnp.arange(static.n_arms, dtype=jnp.float32) / static.n_arms
        self.reward_fn = get_reward(static.reward) if static.reward else None

    def default_hyper(self) -> ToyHyper:
        return ToyHyper()

    def validate(self, hyper: ToyHyper) -> None:
        if self.static.batch_size > self.static.buffer_size:
            raise ValueError(
                f"batch_size ({self.static.batch_size}) > buffer_size ({self.static.buffer_size})"
            )

    def init(self, key, hyper):
        return {"q": jnp.zeros(self.static.n_arms), "key": key, "t": jnp.int32(0)}

    def _step(self, c, hyper):
        key, k1, k2, k3 = jax.random.split(c["key"], 4)
        explore = jax.random.uniform(k1) < hyper.eps
        arm = jnp.where(explore, jax.random.randint(k2, (), 0, self.static.n_arms), c["q"].argmax())
        r = self.means[arm] + 0.3 * jax.random.normal(k3)
        if self.reward_fn is not None:
            r = r + self.reward_fn(_inputs(arm, self.static.n_arms, c["t"]), hyper)[0]
        q = c["q"].at[arm].add(hyper.lr * (r - c["q"][arm]))
        return {"q": q, "key": key, "t": c["t"] + 1}

    def run_chunk(self, carry, hyper):
        inner = self.static.iterations_per_chunk // self.static.evals_per_chunk

        def eval_point(c, _):
            c = jax.lax.fori_loop(0, inner, lambda _, c: self._step(c, hyper), c)
            m = {
                "eval/score": self.means[c["q"].argmax()],
                "train/q_max": c["q"].max(),
                "iteration": c["t"],
                "env_steps": c["t"] * 2,
            }
            return c, m

        if self.static.sleep_s:
            jax.debug.callback(lambda: time.sleep(self.static.sleep_s))
        return jax.lax.scan(eval_point, carry, None, length=self.static.evals_per_chunk)

    def learner_state(self, carry):
        return {"q": carry["q"]}

    def evaluate(self, learner_state, hyper, key):
        return {"eval/greedy_mean": self.means[learner_state["q"].argmax()]}


def toy_preset(
    n_arms: int = 3,
    n_chunks: int = 3,
    iterations_per_chunk: int = 8,
    batch_size: int = 4,
    buffer_size: int = 16,
    reward: str = "",
    sleep_s: float = 0.0,
):
    """Toy bandit for launcher tests."""
    static = ToyStatic(
        n_arms, n_chunks, iterations_per_chunk, 2, batch_size, buffer_size, reward, sleep_s
    )
    return ToyTrainer(static), {}


def register_toy() -> None:
    presets.register_preset("toy", toy_preset, replace=True)


register_toy()

SPEC = {
    "name": "toy-grid",
    "preset": "toy",
    "seeds": 2,
    "overrides": {"eps": 0.1},
    "axes": {"grid": {"lr": [0.1, 0.5], "n_arms": [2, 3]}},
}


def _npz(res):
    return {c: {k: v.copy() for k, v in m.items()} for c, m in res.metrics.items()}


def _assert_same(a, b, rtol=0.0):
    assert a.keys() == b.keys()
    for c in a:
        for k in a[c]:
            np.testing.assert_allclose(a[c][k], b[c][k], rtol=rtol, err_msg=f"config {c} {k}")


def test_sweep_groups_summary_and_files(tmp_path):
    res = sweep.run_sweep(SPEC, tmp_path / "run", quiet=True)
    assert res.complete and len(res.configs) == 4
    assert {c["group"] for c in res.configs} == {0, 1}  # n_arms is static: two compiles
    assert res.metrics[0]["eval/score"].shape == (2, 6)
    for name in ["spec.toml", "configs.json", "summary.csv", "summary.json", "curves.png"]:
        assert (tmp_path / "run" / name).exists(), name
    assert (tmp_path / "run" / "metrics" / "index.json").exists()
    row = res.summary[0]
    assert {"level", "speed", "stability_within", "stability_across"} <= row.keys()
    assert 0.0 <= row["level"] <= 1.0 and not row["diverged"]
    # the newest unit's and the previous (fallback) unit's of each batch (two groups)
    assert len(res.learner_checkpoints()) == 4
    assert sweep.evaluate_sweep(tmp_path / "run")[0]["config_id"] == 0


def test_resume_after_stop_equals_uninterrupted(tmp_path):
    spec = {**SPEC, "seeds": 3, "max_batch": 4}  # 6 runs per group -> batches of 4 and 2 (+2 pad)
    full = sweep.run_sweep(spec, tmp_path / "full", quiet=True)
    part = sweep.run_sweep(spec, tmp_path / "cut", quiet=True, max_chunks=4)
    assert not part.complete
    # A kill during a checkpoint write leaves only a stray temporary file behind.
    (tmp_path / "cut" / "ckpt" / ".g000_b001.msgpack.tmp999").write_bytes(b"torn")
    part = sweep.run_sweep(spec, tmp_path / "cut", quiet=True, resume=True, max_chunks=3)
    assert not part.complete
    done = sweep.run_sweep(spec, tmp_path / "cut", quiet=True, resume=True)
    assert done.complete
    _assert_same(_npz(full), _npz(done))
    assert done.summary == full.summary


KILL_CHILD = """
import sys
sys.path.insert(0, {tests!r})
import test_sweep  # registers the toy preset
from homing_jax.launch.sweep import run_sweep
run_sweep({spec!r}, {out!r}, quiet=True)
"""


def test_resume_after_sigkill_equals_uninterrupted(tmp_path):
    spec = {"preset": "toy", "seeds": 2, "overrides": {"n_chunks": 6, "sleep_s": 0.1},
            "axes": {"grid": {"lr": [0.1, 0.4]}}}  # fmt: skip
    out = tmp_path / "killed"
    code = KILL_CHILD.format(tests=str(Path(__file__).parent), spec=spec, out=str(out))
    child = subprocess.Popen([sys.executable, "-c", code], env=dict(os.environ))
    ckpt = out / "ckpt" / "g000_b000.msgpack"
    deadline = time.monotonic() + 120
    while not ckpt.exists() and child.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    os.kill(child.pid, signal.SIGKILL)  # no chance to clean up: a real crash
    child.wait()
    from homing_jax.io.checkpoint import load_extra

    assert 1 <= load_extra(ckpt)["chunk"] < 6, "the child should die mid-sweep"
    resumed = sweep.run_sweep(spec, out, quiet=True, resume=True)
    full = sweep.run_sweep(spec, tmp_path / "full", quiet=True)
    _assert_same(_npz(full), _npz(resumed))


def test_resume_refuses_other_spec_and_overwrite(tmp_path):
    sweep.run_sweep(SPEC, tmp_path / "r", quiet=True, max_chunks=1)
    with pytest.raises(ValueError, match="already holds"):
        sweep.run_sweep(SPEC, tmp_path / "r", quiet=True)
    with pytest.raises(ValueError, match="differs"):
        sweep.run_sweep({**SPEC, "seeds": 3}, tmp_path / "r", quiet=True, resume=True)


def test_sharded_equals_unsharded(tmp_path):
    assert len(jax.devices()) == 4
    spec = {"preset": "toy", "seeds": 1, "axes": {"grid": {"lr": [0.1, 0.3, 0.6]}}}
    one = sweep.run_sweep(spec, tmp_path / "one", quiet=True, devices=jax.devices()[:1])
    four = sweep.run_sweep(spec, tmp_path / "four", quiet=True)  # 3 runs padded to 4
    # XLA:CPU vectorises a 3-lane and a 1-lane program differently: last-ulp differences.
    _assert_same(_npz(one), _npz(four), rtol=1e-6)


@pytest.mark.parametrize("width, n_dev", [(1, 1), (2, 1), (1, 4), (2, 4)])
def test_vmap_width_equals_vmap(tmp_path, width, n_dev):
    # 7 runs: on one device groups of `width` plus a remainder (7 = 3x2 + 1); on four devices
    # 8 lanes (one pad) of 2 per device. The same runs, one after another or side by side.
    spec = {"preset": "toy", "seeds": 7, "axes": {"grid": {"lr": [0.1]}}}
    devices = jax.devices()[:n_dev]
    ref = sweep.run_sweep(spec, tmp_path / "vmap", quiet=True, devices=devices)
    mapped = sweep.run_sweep(
        {**spec, "vmap_width": width}, tmp_path / "map", quiet=True, devices=devices
    )
    assert {v.shape[0] for m in _npz(mapped).values() for v in m.values()} == {7}  # per run
    _assert_same(_npz(ref), _npz(mapped), rtol=1e-6)
    spec_toml = (tmp_path / "map" / "spec.toml").read_text()
    assert f"vmap_width = {width}" in spec_toml


def test_vmap_width_must_be_a_positive_int(tmp_path):
    with pytest.raises(ValueError, match="vmap_width"):
        sweep.run_sweep({"preset": "toy", "vmap_width": 0}, tmp_path / "x", quiet=True)


def test_divergent_config_is_masked(tmp_path):
    spec = {"preset": "toy", "seeds": 2, "axes": {"grid": {"lr": [0.2, 1e20]}}}
    res = sweep.run_sweep(spec, tmp_path / "d", quiet=True)
    ok, bad = res.summary
    assert not ok["diverged"] and np.isfinite(ok["level"])
    assert bad["diverged"] and bad["diverged_seeds"] == 2 and np.isnan(bad["level"])
    assert len(res.index["groups"][0]["diverged"]) == 2
    # the summary names what went NaN/inf; the finite config has no such entry
    named = bad["nonfinite"].split(", ")
    assert named and set(named) <= set(res.metrics[1]) and "nonfinite" not in ok
    assert all(not np.isfinite(res.metrics[1][k]).all() for k in named)


def test_curves_of_nothing_finite_plot_without_warnings(tmp_path):
    import warnings

    from homing_jax.io.summary import plot_curves

    x = np.arange(3.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a matplotlib warning would fail here
        plot_curves(tmp_path / "c.png", [("a", x, np.zeros((0, 3))),
                                         ("b", x, np.full((2, 3), np.nan))], "score")  # fmt: skip
    assert (tmp_path / "c.png").stat().st_size > 1000


def test_curve_axis_labels_are_words():
    from homing_jax.io.summary import metric_words

    assert metric_words("eval/success") == "success rate, greedy test (eval/success)"
    assert metric_words("success_rate") == "success rate (success_rate)"
    assert metric_words("loss") == "loss"


def test_random_axes_are_reproducible():
    spec = sweep.parse_spec(
        {"preset": "toy", "seed": 3, "axes": {"grid": {"n_arms": [2, 3]}, "random": {
            "count": 4, "lr": {"log_uniform": [1e-3, 1e-1]}, "eps": {"uniform": [0.0, 0.5]}}}}
    )  # fmt: skip
    a, b = sweep.expand(spec), sweep.expand(spec)
    assert a == b and len(a) == 8
    assert all(1e-3 <= c["lr"] <= 1e-1 and 0 <= c["eps"] <= 0.5 for c in a)


@pytest.mark.parametrize(
    ("spec", "exc", "match"),
    [
        ({"seeds": 0}, ValueError, "seeds"),
        ({"overrides": {"lr": -0.1}}, ValueError, "'lr' must be >= 0"),
        ({"overrides": {"eps": -1.0}}, ValueError, "'eps' must be >= 0"),
        ({"overrides": {"lr": "fast"}}, ValueError, "'lr' must be numeric"),
        ({"overrides": {"batch_size": 32}}, ValueError, "batch_size \\(32\\) > buffer_size"),
        ({"overrides": {"gamma": 0.9}}, KeyError, "unknown override key 'gamma'.*lr"),
        ({"preset": "nope"}, KeyError, "unknown preset 'nope'; known: .*toy"),
        ({"axes": {"random": {"lr": {"log_uniform": [0, 1]}}}}, ValueError, "lo > 0"),
        ({"axes": {"grid": {"lr": []}}}, ValueError, "non-empty"),
        ({"sedes": 2}, ValueError, "unknown spec keys"),
    ],
)
def test_bad_input_fails_before_compiling(tmp_path, monkeypatch, spec, exc, match):
    def no_compile(*a, **k):
        raise AssertionError("compiled before validating")

    monkeypatch.setattr(jax, "jit", no_compile)
    with pytest.raises(exc, match=match):
        sweep.run_sweep({"preset": "toy", **spec}, tmp_path / "x", quiet=True)
    assert not (tmp_path / "x").exists()


def test_example_specs_parse():
    from pathlib import Path

    for path in sorted((Path(__file__).parents[1] / "train" / "sweeps").glob("*.toml")):
        spec = sweep.parse_spec(path)
        assert spec.name == path.stem and len(sweep.expand(spec)) >= 1, path


def test_progress_line_reports_rates():
    import io

    from homing_jax.io.progress import ProgressBar

    stream = io.StringIO()
    bar = ProgressBar(4, "g0", iterations_per_step=100, stream=stream, log_every_s=0.0)
    bar.update(1, env_steps=1000.0)
    bar.update(3, env_steps=3000.0)
    out = stream.getvalue()
    assert "4/4" in out and "it/s" in out and "env-steps/s" in out and "ETA" in out
    quiet = io.StringIO()
    ProgressBar(2, quiet=True, stream=quiet).update(2)
    assert quiet.getvalue() == ""


def test_chunk_traced_once_and_host_time_recorded(tmp_path, monkeypatch):
    traces = []
    run_chunk = ToyTrainer.run_chunk

    def counted(self, carry, hyper):
        traces.append(1)
        return run_chunk(self, carry, hyper)

    monkeypatch.setattr(ToyTrainer, "run_chunk", counted)
    spec = {"preset": "toy", "seeds": 2, "overrides": {"n_arms": 7}}  # a fresh trainer
    res = sweep.run_sweep(spec, tmp_path / "t", quiet=True)
    assert len(traces) == 1  # the primary-metric check's trace is the one that gets compiled
    doc = json.loads((res.run_dir / "timing.json").read_text())
    timing, phases = doc["chunks"], doc["phases"]
    assert len(timing) == 3 and all(0 <= t["host_s"] <= t["seconds"] for t in timing)
    # the launcher's phases are recorded and add up to no more than the whole sweep
    assert set(phases) == {"setup_s", "inputs_s", "init_s", "checkpoint_s", "finish_s", "total_s"}
    # a chunk's period (time since the previous hand-over) already spans the checkpoint
    # written after it, so checkpoint_s is not added again
    parts = sum(v for k, v in phases.items() if k not in ("total_s", "checkpoint_s"))
    parts += sum(t["seconds"] for t in timing)
    assert all(v >= 0 for v in phases.values()) and parts <= phases["total_s"] * 1.01
    assert phases["checkpoint_s"] <= phases["total_s"]
    # the metrics worker records every chunk once, in order, and stops with the batch
    assert [t["chunk"] for t in timing] == [0, 1, 2]
    assert not [t for t in threading.enumerate() if t.name.startswith("sweep-metrics")]


@pytest.mark.parametrize("interval_s", [0.0, 1e9])
def test_metrics_handed_over_in_order_at_any_interval(interval_s):
    # Short chunks are fetched several at a time (every interval_s); the recorded metrics and
    # timings must be those of fetching each chunk at once, and a collect leaves none behind.
    from homing_jax.io.progress import ProgressBar

    store = types.SimpleNamespace(timings=[])
    bar = ProgressBar(5, quiet=True)
    flight = InFlight(0, 0, 3, 2, {}, store, bar, interval_s=interval_s)
    want = []
    try:
        for k in range(5):
            flight.before_dispatch()
            m = {"score": jnp.full((3, 1), float(k)), "env_steps": jnp.full((3, 1), 10 * (k + 1))}
            want.append(np.full((3, 1), float(k)))
            flight.push(k, m, dispatch_s=0.001)
        if interval_s > 1e6:  # nothing handed over yet: all five chunks wait in the stash
            assert len(flight.stashed) == 5 and store.timings == []
        flight.collect()
        assert not flight.stashed and not flight.pending
    finally:
        flight.close()
    assert [t["chunk"] for t in store.timings] == [0, 1, 2, 3, 4]
    np.testing.assert_array_equal(flight.metrics["score"], np.concatenate(want, 1))
    assert flight.metrics["env_steps"].shape == (3, 5)
    assert all(0 <= t["host_s"] <= t["seconds"] for t in store.timings)
    assert bar.done == 5 and bar.env_steps == 2 * 50  # two real runs of 10 steps per chunk
