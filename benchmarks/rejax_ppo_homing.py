"""rejax's PPO trained on our homing task through the gymnax adapter (an external algorithm).

The task (``make_homing(scene, obs="state")``, privileged: the state observation reads the true
pose and target bearing) is wrapped by :class:`homing_jax.interop.gymnax_env.GymnaxEnv` and
given the five-tuple step that rejax 0.1.3 unpacks (:func:`legacy_step_api`). rejax's own
``evaluate`` scores the policy (``--eval-episodes`` episodes, its act with its own small
epsilon) every ``--eval-every`` env steps. Prints one JSON object.

    python benchmarks/rejax_ppo_homing.py --timesteps 4096 --num-envs 8 --num-steps 16
"""

from __future__ import annotations

import argparse
import json
import time
from importlib.metadata import version

import jax
import numpy as np

import homing_jax

homing_jax.import_mjx_quietly()  # before anything imports mujoco.mjx (its warp notices)

from homing_jax.interop.gymnax_env import GymnaxEnv, legacy_step_api  # noqa: E402
from homing_jax.tasks.homing import make_homing  # noqa: E402


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scene", default="room8")
    p.add_argument("--reward", default="simple")
    p.add_argument("--timesteps", type=int, default=4096)
    p.add_argument("--num-envs", type=int, default=8)
    p.add_argument("--num-steps", type=int, default=16)
    p.add_argument("--eval-every", type=int, default=2048)
    p.add_argument("--eval-episodes", type=int, default=8)
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args()

    import rejax
    from rejax.evaluate import evaluate

    env = legacy_step_api(GymnaxEnv(make_homing(a.scene, obs="state", reward=a.reward)))
    params = env.default_params
    algo = rejax.PPO.create(
        env=env, env_params=params, total_timesteps=a.timesteps, eval_freq=a.eval_every,
        num_envs=a.num_envs, num_steps=a.num_steps, num_epochs=2, num_minibatches=2,
        learning_rate=3e-4, skip_initial_evaluation=True,
    )  # fmt: skip

    def eval_callback(algo, ts, rng):
        act = algo.make_act(ts)
        lengths, returns = evaluate(act, rng, env, params, a.eval_episodes,
                                    params.max_steps_in_episode)  # fmt: skip
        return returns.mean(), lengths.mean()

    algo = algo.replace(eval_callback=eval_callback)
    train = jax.jit(algo.train)
    t0 = time.perf_counter()
    compiled = train.lower(jax.random.PRNGKey(a.seed)).compile()
    compile_s = time.perf_counter() - t0
    t1 = time.perf_counter()
    _, (ret, length) = jax.block_until_ready(compiled(jax.random.PRNGKey(a.seed)))
    run_s = time.perf_counter() - t1
    out = {
        "device": str(jax.devices()[0].device_kind),
        "versions": {k: version(k) for k in ("jax", "rejax", "gymnax", "mujoco-mjx")},
        "task": f"homing {a.scene} obs=state (privileged) reward={a.reward}",
        "config": vars(a),
        "compile_s": round(compile_s, 2),
        "run_s": round(run_s, 2),
        "env_steps_per_s": round(a.timesteps / max(run_s, 1e-9)),
        "eval_env_steps": [a.eval_every * (i + 1) for i in range(len(np.asarray(ret)))],
        "eval_return_mean": np.asarray(ret).round(3).tolist(),
        "eval_length_mean": np.asarray(length).round(1).tolist(),
    }
    print(json.dumps(out))


if __name__ == "__main__":
    main()
