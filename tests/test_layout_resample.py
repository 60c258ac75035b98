"""Per-episode procedural layouts (``resample_layouts``): a robot gets a fresh room every episode.

CPU scale with ``obs="state"`` -- PRIVILEGED (the true target distance and bearing): these runs
check the resampling pipeline, never the report's task. Chunks of one move let a test see, per
robot, the move that ended its episode (``env_state.done``) and the reset call that follows.
"""

import dataclasses
from pathlib import Path

import jax
import numpy as np
import pytest

from homing_jax.engine.loop import as_arrays
from homing_jax.engine.trainer import TrainStatic
from homing_jax.experiments.homing.build import build_dqn_homing
from homing_jax.launch import sweep
from homing_jax.tasks import layouts as lay

SCENE = "room10_partitions"
SPEC = Path(__file__).parents[1] / "train" / "dqn_layouts_resampled_camera.toml"


def _static(**kw) -> dict:
    # 4-move episodes: in one-move chunks about one call in five ends an episode
    return dict(
        scene=SCENE, obs="state", reward="simple", max_steps=4,
        network_kwargs={"hidden_sizes": (8,)}, n_envs=4, steps_per_chunk=1, n_chunks=1,
        replay_size=64, batch_size=4, learning_starts=8, strategy="episodic", n_episodes=10,
        layouts=True, collision_reset="new", **kw,
    )  # fmt: skip


def _changed(a: lay.LayoutFields, b: lay.LayoutFields) -> np.ndarray:
    """``[n]`` bool: robot's layout fields differ between ``a`` and ``b``."""
    diff = [np.asarray(x != y).reshape(x.shape[0], -1).any(-1) for x, y in zip(
        jax.tree.leaves(a), jax.tree.leaves(b), strict=True)]  # fmt: skip
    return np.any(diff, axis=0)


def _on_sites(xy, layout: lay.LayoutFields, sites) -> np.ndarray:
    """``[n]`` bool: each robot's ``xy`` is one of its layout's spawn sites."""
    sp = np.asarray(layout.site_pos[:, sites, :2])
    return np.linalg.norm(sp - np.asarray(xy)[:, None], axis=-1).min(axis=1) < 1e-5


def test_layouts_change_exactly_where_episodes_end():
    tr = build_dqn_homing(**_static(resample_layouts=True))
    assert tr.static.resample_layouts and tr.static.resample_pool == 0
    sites = lay.spawn_sites(tr.task.scene)
    hyper = as_arrays(tr.default_hyper())
    ends = resets = 0
    with jax.debug_key_reuse(True):  # typed keys: consuming one twice fails while tracing
        carry = jax.jit(tr.init)(jax.random.key(0), hyper)
        chunk = jax.jit(tr.run_chunk)
        for _ in range(16):
            before, was_done = carry.layout, np.asarray(carry.env_state.done)
            carry, m = chunk(carry, hyper)
            ended = np.asarray(carry.env_state.done)
            # a fresh room where the episode ended on this move, the same room everywhere else
            np.testing.assert_array_equal(_changed(before, carry.layout), ended)
            # the reset call after an end spawns the robot's target in its new room
            on = _on_sites(carry.env_state.task.target_xy, carry.layout, sites)
            assert on[was_done].all()
            ends, resets = ends + ended.sum(), resets + was_done.sum()
    assert ends >= 4 and resets >= 3  # 4-move episodes: at least one end per robot
    assert float(m["updates"][0]) > 0  # learner updates ran under the checker too


def test_off_keeps_layouts_and_key_stream():
    tr = build_dqn_homing(**_static())
    assert tr.static.resample_layouts is False and TrainStatic().resample_layouts is False
    hyper = as_arrays(tr.default_hyper())
    carry = jax.jit(tr.init)(jax.random.PRNGKey(0), hyper)
    layout0, key = carry.layout, carry.key
    chunk = jax.jit(tr.run_chunk)
    for _ in range(6):
        carry, _ = chunk(carry, hyper)
        key = jax.random.split(key, 4)[0]  # the carry's key advances exactly as before
    np.testing.assert_array_equal(np.asarray(carry.key), np.asarray(key))
    assert float(np.asarray(carry.totals)[1]) > 0  # episodes ended...
    assert not _changed(layout0, carry.layout).any()  # ...and every robot kept its room


def test_bad_config_is_refused():
    with pytest.raises(ValueError, match="needs layouts"):
        TrainStatic(resample_layouts=True)
    with pytest.raises(ValueError, match="resample_pool"):
        TrainStatic(n_envs=2, layouts=lay.LayoutStatic(), resample_layouts=True, resample_pool=3)
    with pytest.raises(ValueError, match="collision_reset='new'"):  # the report's restart
        build_dqn_homing(layouts=True, resample_layouts=True)


def test_resampled_spec_runs_as_a_tiny_privileged_sweep(tmp_path):
    spec = sweep.parse_spec(SPEC)
    ov = spec.overrides
    assert ov["layouts"] is True and ov["resample_layouts"] is True
    assert (ov["obs"], ov["network"], ov["stack"]) == ("camera_lidar", "nature_cnn", 4)
    # CPU scale: obs "state" is PRIVILEGED (true target distance and bearing)
    tiny = {**ov, "obs": "state", "network": "mlp", "network_kwargs": {"hidden_sizes": [8]},
            "stack": 1, "n_envs": 4, "max_steps": 5, "replay_size": 200, "batch_size": 8,
            "learning_starts": 16, "updates_per_step": 1, "steps_per_chunk": 10, "n_chunks": 2,
            "eval_in_chunk": False, "n_episodes": 20}  # fmt: skip
    spec = dataclasses.replace(spec, overrides=tiny, seeds=2, primary_metric="success_rate")
    res = sweep.run_sweep(spec, out=tmp_path / "run", quiet=True)
    assert res.complete
    m = res.metrics[0]
    assert m["env_steps"].shape[:2] == (2, 2) and (m["episodes"].sum(axis=1) > 0).all()


def test_pool_hands_fresh_layouts_to_the_first_finished_robots():
    old = {"a": np.zeros((5, 2), np.float32)}
    sample = lambda k, m: {"a": 1.0 + np.arange(m, dtype=np.float32)[:, None] * np.ones(2)}  # noqa: E731
    ended = np.array([False, True, False, True, True])
    out = lay.resample_ended(jax.random.key(0), old, ended, sample, pool=2)["a"][:, 0]
    np.testing.assert_array_equal(out, [0, 1, 0, 2, 0])  # pool[0], pool[1]; the third waits
    out = lay.resample_ended(jax.random.key(0), old, ended, sample, pool=0)["a"][:, 0]
    np.testing.assert_array_equal(out, [0, 2, 0, 4, 5])  # every finished robot, its own draw
