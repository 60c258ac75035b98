"""The sweep stops a batch once every run of it has spent its counted-episode budget
(``stop_at_budget``), records it, resumes as finished, and pads the results."""

import dataclasses
import json

import jax.numpy as jnp
import numpy as np
import pytest
from flax import struct

from homing_jax.launch import presets, sweep


@struct.dataclass
class BudgetHyper:
    rate: float = 1.0  # counted episodes per chunk


@dataclasses.dataclass(frozen=True)
class BudgetStatic:
    n_chunks: int = 10
    n_episodes: int = 5
    stop_at_budget: bool = True


class BudgetTrainer:
    """Counts ``rate`` episodes a chunk; ``training_done`` once ``n_episodes`` are counted."""

    name = "budget_toy"
    primary_metric = "success_rate"
    iterations_per_chunk = 4

    def __init__(self, static: BudgetStatic):
        self.static, self.n_chunks = static, static.n_chunks

    def default_hyper(self) -> BudgetHyper:
        return BudgetHyper()

    def init(self, key, hyper):
        return {"counted": jnp.float32(0.0), "t": jnp.int32(0)}

    def run_chunk(self, carry, hyper):
        c, t = carry["counted"] + hyper.rate, carry["t"] + self.iterations_per_chunk
        m = {"counted_episodes": c, "training_done": (c >= self.static.n_episodes) * 1.0,
             "success_rate": c / 10.0, "env_steps": t}  # fmt: skip
        return {"counted": c, "t": t}, jax_tree_add_axis(m)

    def learner_state(self, carry):
        return {"counted": carry["counted"]}


def jax_tree_add_axis(m):
    return {k: jnp.asarray(v)[None] for k, v in m.items()}


presets.register_preset(
    "budget_toy", lambda **kw: (BudgetTrainer(BudgetStatic(**kw)), {}), replace=True
)


def _chunks_run(run_dir):
    return len(json.loads((run_dir / "timing.json").read_text())["chunks"])


@pytest.mark.parametrize("max_batch", [None, 4])
def test_sweep_stops_once_every_run_spent_its_budget(tmp_path, max_batch):
    # rate 1 spends the 5-episode budget at chunk 5, rate 2 at chunk 3 (of 10); max_batch 4
    # puts each config's 4 seeds in a batch (4 test devices) of its own
    spec = {"preset": "budget_toy", "seeds": 4, "axes": {"grid": {"rate": [1.0, 2.0]}}}
    if max_batch:
        spec["max_batch"] = max_batch
    run = tmp_path / "run"
    res = sweep.run_sweep(spec, run, quiet=True)
    assert res.complete
    # one batch of both runs: 5 chunks; one batch each: 5 + 3 chunks
    assert _chunks_run(run) == (5 if max_batch is None else 8)
    budget = sorted((run / "ckpt").glob("g000_b*_budget.json"))
    assert [json.loads(p.read_text())["chunk"] for p in budget] == ([5] if max_batch is None
                                                                    else [5, 3])  # fmt: skip
    index = json.loads((run / "metrics" / "index.json").read_text())
    assert index["groups"][0]["n_chunks"] == 5
    for c, last in ((0, 5.0), (1, 10.0 if max_batch is None else 6.0)):
        m = res.metrics[c]["counted_episodes"]
        assert m.shape == (4, 5) and (m[:, -1] == last).all()  # padded: its last point again
    res2 = sweep.run_sweep(spec, run, resume=True, quiet=True)  # finished: nothing runs
    assert res2.complete and _chunks_run(run) == (5 if max_batch is None else 8)


def test_without_stop_at_budget_all_chunks_run(tmp_path):
    spec = {"preset": "budget_toy", "seeds": 2, "overrides": {"stop_at_budget": False}}
    res = sweep.run_sweep(spec, tmp_path / "run", quiet=True)
    assert res.complete and _chunks_run(tmp_path / "run") == 10
    assert not list((tmp_path / "run" / "ckpt").glob("*_budget.json"))
    np.testing.assert_array_equal(res.metrics[0]["counted_episodes"][0], np.arange(1, 11))
