"""Smoke test: one jitted reset + steps of the homing task per scene, observation and autoreset.

All 4 x 4 x 2 combinations would be 32 compiles (minutes on 2 cores), so the grid is covered
along its axes, each case one compile: every observation mode in room8 (``next_step``), the
``same_step`` autoreset in room8, and every other scene with the ``state`` observation. Images are
8 px and episodes one move long, so the second step runs the autoreset. PRNG keys are typed
and checked for reuse (``jax.debug_key_reuse``).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from homing_jax.sim.scene import list_scenes
from homing_jax.tasks.core import AUTORESET_MODES
from homing_jax.tasks.homing import OBSERVATIONS, make_homing

# the facing arenas (facing_arena, facing_arena_paper) have one spawn site: the facing task's
SCENES = [s for s in list_scenes() if not s.startswith("facing_arena")]
CASES = (
    [("room8", obs, "next_step") for obs in OBSERVATIONS.names()]
    + [("room8", "state", mode) for mode in AUTORESET_MODES if mode != "next_step"]
    + [(scene, "state", "next_step") for scene in SCENES if scene != "room8"]
)


def _episode(env):
    def run(key, hyper, model):
        k_reset, k_steps = jax.random.split(key)
        state, ts0 = env.reset(k_reset, hyper, model)

        def step(state, x):  # a scan: the step is compiled once for both calls
            key, action = x
            return env.step(key, state, action, hyper, model)

        # the second step comes after the one-move episode's end: the autoreset
        xs = (jax.random.split(k_steps), jnp.arange(2, dtype=jnp.int32))
        _, ts = jax.lax.scan(step, state, xs)
        return ts0, jax.tree.map(lambda x: x[0], ts), jax.tree.map(lambda x: x[1], ts)

    return jax.jit(run)


def test_cases_cover_every_axis():
    assert {c[0] for c in CASES} == set(SCENES) and len(SCENES) >= 3
    assert {c[1] for c in CASES} == set(OBSERVATIONS.names())
    assert {c[2] for c in CASES} == set(AUTORESET_MODES)


@pytest.mark.parametrize(("scene", "obs", "autoreset"), CASES)
def test_reset_and_step(scene, obs, autoreset):
    env = make_homing(scene, obs=obs, autoreset=autoreset, image_px=8, max_steps=1,
                      reward="simple")  # fmt: skip
    with jax.debug_key_reuse(True):
        ts0, ts1, ts2 = _episode(env)(jax.random.key(0), env.default_hyper(), env.scene.mjx_model)
    for ts in (ts0, ts1, ts2):
        assert ts.obs.shape == tuple(env.obs_spec.shape) and ts.obs.dtype == env.obs_spec.dtype
        assert np.isfinite(np.asarray(ts.reward)) and np.all(np.isfinite(np.asarray(ts.obs, float)))
    # one move per episode: the first step ends it by truncation (no collision in one move
    # from a spawn site), the next call starts a new episode
    assert bool(ts1.truncated) or bool(ts1.terminated)
    assert not bool(ts0.done)
    if autoreset == "next_step":
        assert bool(ts2.first)
