"""``traced_once`` and ``replayed``: one trace of the Python, replayed under vmap and jit, bit
for bit."""

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from homing_jax.launch.lapack_batch import safe_runs_for_jaxpr, safe_runs_per_call
from homing_jax.sim.tracing import traced_once

CALLS = []


def _program(params, key):
    CALLS.append(1)  # counts the Python traces

    def body(c, k):
        x = c["x"] + jax.random.normal(k, c["x"].shape) * params["s"]
        return {"x": x, "n": c["n"] + 1}, jnp.sum(x)

    m = params["a"] @ params["a"].T + 4.0 * jnp.eye(3)
    c, ys = jax.lax.scan(body, {"x": jax.scipy.linalg.cho_factor(m)[0][0], "n": jnp.int32(0)},
                         jax.random.split(key, 5))  # fmt: skip
    return {"final": c, "sums": ys}


def _example(i):
    p = {"a": np.full((3, 3), 0.1 * i, np.float32), "s": np.float32(0.5 + i)}
    return p, np.asarray(jax.random.PRNGKey(i))


def test_replay_equals_the_function_unbatched_vmapped_and_jitted():
    CALLS.clear()
    closed, replay = traced_once(_program, *_example(0))
    assert len(CALLS) == 1
    args = [_example(i) for i in range(3)]
    batched = jax.tree.map(lambda *x: np.stack(x), *args)
    want = jax.vmap(_program)(*batched)
    traces = len(CALLS)
    got = jax.jit(jax.vmap(replay))(*batched)
    assert len(CALLS) == traces  # the replay ran no Python of the program
    chex.assert_trees_all_equal(got, want)  # bit for bit
    chex.assert_trees_all_equal(replay(*args[2]), _program(*args[2]))
    assert int(got["final"]["n"][0]) == 5 and got["sums"].shape == (3, 5)


def test_the_jaxpr_gives_the_safe_run_count_and_a_wrong_structure_is_refused():
    closed, replay = traced_once(_program, *_example(0))
    one = jax.tree.map(lambda x: np.asarray(x)[None], _example(0))
    # one 3 x 3 Cholesky per run: the unbatched jaxpr gives what the vmapped one does
    assert safe_runs_for_jaxpr(closed.jaxpr) == safe_runs_per_call(jax.vmap(_program), *one)
    assert safe_runs_for_jaxpr(closed.jaxpr) == (200_000 - 1) // (3**3 // 3)
    with pytest.raises(ValueError, match="traced with"):
        replay({"a": np.zeros((3, 3), np.float32)}, np.zeros(2, np.uint32))


def _physics_like(m, d):
    CALLS.append(1)
    y = d["x"] * m["k"] + jnp.sin(d["x"]).sum()
    return {"x": jax.lax.fori_loop(0, 3, lambda i, v: v * 0.5 + m["k"], y)}


def test_replayed_traces_once_per_shape_and_is_bit_identical():
    from homing_jax.sim import tracing

    fn = tracing.replayed(_physics_like)
    m = {"k": jnp.float32(1.5)}
    d = {"x": jnp.linspace(0.0, 1.0, 4, dtype=jnp.float32)}
    CALLS.clear()
    before = dict(tracing.stats)
    chex.assert_trees_all_equal(fn(m, d), _physics_like(m, d))  # eager: fn itself
    assert len(CALLS) == 2 and tracing.stats == before

    def program(m, d):  # the model closed over (concrete), the data traced, as in a trainer
        return fn(m, fn(m, d))

    CALLS.clear()
    got = jax.jit(lambda d: program(m, d))(d)
    assert len(CALLS) == 1  # one trace for both calls of this program...
    got2 = jax.jit(lambda d, k: fn({"k": k}, d))(d, m["k"])
    assert len(CALLS) == 1  # ...and none for another program of the same shapes
    assert tracing.stats["misses"] == before["misses"] + 1
    assert tracing.stats["hits"] == before["hits"] + 2
    tracing.enabled[0] = False
    try:
        want = jax.jit(lambda d: _physics_like(m, _physics_like(m, d)))(d)
        want2 = jax.jit(lambda d, k: _physics_like({"k": k}, d))(d, m["k"])
        xs = {"x": jnp.stack([d["x"], 2 * d["x"], -d["x"]])}
        want_v = jax.jit(jax.vmap(lambda d: _physics_like(m, d)))(xs)
    finally:
        tracing.enabled[0] = True
    chex.assert_trees_all_equal(got, want)
    chex.assert_trees_all_equal(got2, want2)
    chex.assert_trees_all_equal(jax.jit(jax.vmap(lambda d: fn(m, d)))(xs), want_v)
    CALLS.clear()
    jax.jit(fn)(m, {"x": jnp.zeros(5, jnp.float32)})  # another shape: traced again
    assert len(CALLS) == 1
