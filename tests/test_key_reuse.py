"""No PRNG key is used twice in a training chunk: the generic trainer under jax.debug_key_reuse.

Typed keys (``jax.random.key``) make JAX track every key: consuming one twice inside the
traced chunk raises ``KeyReuseError`` while tracing. Covered: an online replay learner (DQN on
the facing table: acting, env steps with autoreset, replay add/sample, updates, the exploration
schedule) and the fixed-data regime (DSOM-Q: draws, updates). The end-of-chunk evaluation is
left out: jax 0.10's checker reports a scan over split keys inside two vmaps as reuse even in a
six-line program that uses every key once (``vmap(vmap(scan over split(k)))``), a false alarm.
"""

import dataclasses

import jax
import numpy as np
import pytest

from homing_jax.engine.loop import as_arrays
from homing_jax.experiments.facing.build import build_facing, facing_hyper


@pytest.fixture(autouse=True)
def _reuse_checked():
    # on for these tests only (set at import it would reach every test collected after)
    jax.config.update("jax_debug_key_reuse", True)
    yield
    jax.config.update("jax_debug_key_reuse", False)


def _run(trainer, hyper, chunks: int = 2):
    trainer.static = dataclasses.replace(trainer.static, eval_in_chunk=False)
    carry = jax.jit(trainer.init)(jax.random.key(3), hyper)
    chunk = jax.jit(trainer.run_chunk)
    for _ in range(chunks):
        carry, m = chunk(carry, hyper)
    return carry, {k: float(np.asarray(v)[0]) for k, v in m.items()}


def test_dqn_chunk_uses_every_key_once():
    tr = build_facing(
        regime="online", learner="dqn", network="mlp", n_envs=4, n_episodes=200,
        n_iterations=40, eval_every=20, batch_size=8, learning_starts=16, replay_size=400,
    )  # fmt: skip
    _, m = _run(tr, as_arrays(facing_hyper(tr)))
    assert m["updates"] > 0 and np.isfinite(m["loss"])  # updates ran under the checker
    assert m["episodes"] > 0


def test_dsom_q_dataset_chunk_uses_every_key_once():
    tr = build_facing(regime="fixed", samples="table", n_iterations=40, eval_every=20, n_units=16)
    _, m = _run(tr, as_arrays(facing_hyper(tr, scenario="dev", n_b=20.0)))
    assert m["updates"] == 40 and m["num_allowed"] == 5  # grown at 20, draws done
