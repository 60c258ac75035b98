"""The committed DQN model still homes: the 97/100 room10_partitions model (privileged: lidar +
true target bearing + true pose), tested on CPU."""

from pathlib import Path

import jax
import pytest

from homing_jax.engine.loop import as_arrays
from homing_jax.launch import overrides

MODEL = Path(__file__).resolve().parent.parent / "train" / "models"


def test_partitions_pose_model_reaches_90_percent():
    # the final test of the GPU run that trained it (same key, 100 episodes of 100 moves): it
    # measured 0.97 there, and the same test on CPU gives 0.97 too
    ov = {
        "scene": "room10_partitions", "obs": "lidar_pose", "network": "mlp", "stack": 1,
        "n_envs": 1, "replay_size": 1000, "network_kwargs": {"hidden_sizes": [256, 256]},
        "init_params_path": str(MODEL / "partitions_lidar_pose_mlp256.msgpack"),
        "eval_episodes": 100,
        "lidar_range_m": 3.5,  # the lidar it was trained with (0.90 with the report's 3 m)
    }  # fmt: skip
    trainer, hyper, _, _ = overrides.resolve("dqn_fast", ov)
    assert trainer.task.static.max_steps == 100
    hyper = as_arrays(hyper)
    learner = jax.jit(trainer.init_learner)(jax.random.PRNGKey(0), hyper)  # the loaded model
    # 10,000 moves of 100 robots run here: XLA backend level 1, not the suite's 0 (which
    # compiles faster but runs about 3x slower): 22 s against 33 s on 2 cores
    ev = jax.jit(trainer.evaluate, compiler_options={"xla_backend_optimization_level": 1})
    r = ev(learner, hyper, jax.random.PRNGKey(10_000))
    r = {k: float(v) for k, v in r.items()}
    assert r["episodes"] == 100
    assert r["success_rate"] >= 0.9, r
    assert r["collision_rate"] + r["success_rate"] + r["timeout_rate"] == pytest.approx(1.0)
    assert 0.6 <= r["spl"] <= 1.0
