"""Our DQN (the generic trainer through the env protocol) against rejax's DQN on gymnax CartPole-v1.

Both learners get the same task (gymnax ``CartPole-v1``, 500 steps), the same budget (env steps,
one env, one update per env step), the same network (MLP 64x64), batch, replay size, learning
rate, discount, gradient clip and double-DQN targets, and are scored by the same protocol: the
mean return of 100 greedy (epsilon 0) episodes every ``--eval-every`` env steps, run by
:meth:`homing_jax.interop.gymnax_env.GymnaxTask.evaluate`. Solved: mean >= 475.

Differences that are each library's own (kept, not tuned away): epsilon decays over episodes
here (the report's episodic schedule) and over env steps in rejax; the target net is copied every
``--target-period`` updates here and Polyak-averaged every step in rejax (its default); our loss
is Huber, rejax's l2; rejax's ``done`` merges termination and truncation (gymnax 0.0.x API, so it
does not bootstrap truncated steps), ours bootstraps them.

Prints one JSON object (device, versions, per learner: seconds, compile seconds, curve) and
writes ``docs/figures/cartpole_curves.json`` and ``docs/figures/cartpole_dqn.png`` with ``--plot``.

    python benchmarks/cartpole.py --learners ours --steps 100000 --seeds 3 --plot
    python benchmarks/cartpole.py --learners rejax --steps 100000 --seeds 3 --plot  # merges
"""

from __future__ import annotations

import argparse
import json
import time
from importlib.metadata import version
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

import homing_jax

homing_jax.import_mjx_quietly()  # before anything imports mujoco.mjx (its warp notices)

from homing_jax.engine.trainer import TrainStatic, make_trainer
from homing_jax.interop.gymnax_env import cartpole_task
from homing_jax.learners.dqn import build_dqn
from homing_jax.learners.exploration import ExplorationStatic
from homing_jax.types import EvalPolicy

FIG = Path(__file__).resolve().parents[1] / "docs" / "figures"


def run_ours(a) -> dict:
    """Our DQN through ``make_trainer(GymnaxTask, DQN, ...)``, seeds vmapped."""
    task = cartpole_task()
    learner = build_dqn(
        task.obs_spec, task.num_actions, network="mlp",
        network_kwargs={"hidden_sizes": (64, 64)}, double_dqn=True, max_grad_norm=10.0,
    )  # fmt: skip
    static = TrainStatic(
        n_envs=1, steps_per_chunk=a.eval_every, n_chunks=a.steps // a.eval_every,
        replay_size=a.buffer, batch_size=a.batch, learning_starts=a.learning_starts,
        exploration=ExplorationStatic("episodic", n_episodes=a.eps_episodes,
                                      count_only_successes=False),
        eval_episodes=100, eval_in_chunk=True, name="cartpole_dqn",
    )  # fmt: skip
    trainer = make_trainer(task, learner, static, primary_metric="eval/return_mean")
    h = trainer.default_hyper()
    h = h.replace(
        learner=h.learner.replace(lr=a.lr, gamma=0.99, target_period=a.target_period),
        exploration=h.exploration.replace(eps_start=1.0, eps_end=0.05),
    )
    keys = jax.random.split(jax.random.PRNGKey(a.seed), a.seeds)
    init = jax.jit(jax.vmap(trainer.init, (0, None)))
    chunk = jax.jit(jax.vmap(trainer.run_chunk, (0, None)), donate_argnums=0)
    t0 = time.perf_counter()
    carry = init(keys, h)
    carry, m = chunk(carry, h)
    jax.block_until_ready(m)
    compile_s = time.perf_counter() - t0
    rows = [jax.device_get(m)]
    t1 = time.perf_counter()
    for _ in range(static.n_chunks - 1):
        carry, m = chunk(carry, h)
        rows.append(jax.device_get(m))
    jax.block_until_ready(carry)
    run_s = time.perf_counter() - t1
    curve = np.concatenate([r["eval/return_mean"] for r in rows], 1)  # [seeds, chunks]
    steps = np.concatenate([r["env_steps"] for r in rows], 1)[0]
    return {
        "learner": "homing_jax DQN (make_trainer over GymnaxTask)",
        "compile_and_first_chunk_s": round(compile_s, 2),
        "steady_s": round(run_s, 2),
        "env_steps_per_s": round(float(steps[-1] - steps[0]) * a.seeds / max(run_s, 1e-9)),
        "env_steps": steps.tolist(),
        "return_mean": curve.tolist(),
        "final": curve[:, -1].tolist(),
        "best": curve.max(1).tolist(),
    }


def run_rejax(a) -> dict:
    """rejax's DQN on the same env (gymnax 1.x behind the five-tuple step rejax unpacks)."""
    import gymnax
    import rejax

    from homing_jax.interop.gymnax_env import legacy_step_api

    env, params = gymnax.make("CartPole-v1")
    task = cartpole_task()
    algo = rejax.DQN.create(
        env=legacy_step_api(env), env_params=params, total_timesteps=a.steps,
        eval_freq=a.eval_every, num_envs=1, buffer_size=a.buffer, fill_buffer=a.learning_starts,
        batch_size=a.batch, learning_rate=a.lr, gamma=0.99, max_grad_norm=10.0, ddqn=True,
        eps_start=1.0, eps_end=0.05, exploration_fraction=a.rejax_eps_fraction,
        skip_initial_evaluation=True,
    )  # fmt: skip

    def eval_callback(algo, ts, rng):
        def act(pstate, obs, first):
            q = algo.agent.apply(ts.q_ts.params, obs)
            return jnp.argmax(q, -1).astype(jnp.int32), pstate

        policy = EvalPolicy(init=lambda obs: None, act=act)
        return task.evaluate(rng, policy, task.default_hyper())["return_mean"]

    algo = algo.replace(eval_callback=eval_callback)
    keys = jax.random.split(jax.random.PRNGKey(a.seed), a.seeds)
    train = jax.jit(jax.vmap(algo.train))
    t0 = time.perf_counter()
    lowered = train.lower(keys).compile()
    compile_s = time.perf_counter() - t0
    t1 = time.perf_counter()
    _, curve = lowered(keys)
    curve = np.asarray(jax.block_until_ready(curve))  # [seeds, evals]
    run_s = time.perf_counter() - t1
    steps = (np.arange(curve.shape[1]) + 1) * a.eval_every
    return {
        "learner": f"rejax {version('rejax')} DQN",
        "compile_s": round(compile_s, 2),
        "steady_s": round(run_s, 2),
        "env_steps_per_s": round(a.steps * a.seeds / max(run_s, 1e-9)),
        "env_steps": steps.tolist(),
        "return_mean": curve.tolist(),
        "final": curve[:, -1].tolist(),
        "best": curve.max(1).tolist(),
    }


def plot(out: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.6))
    for name, r in out["results"].items():
        y = np.asarray(r["return_mean"])
        x = np.asarray(r["env_steps"])
        line = ax.plot(x, y.mean(0), label=f"{name} (mean of {y.shape[0]} seeds)")[0]
        ax.fill_between(x, y.min(0), y.max(0), color=line.get_color(), alpha=0.2)
    ax.axhline(475, color="k", ls="--", lw=0.8, label="solved (475)")
    ax.set(xlabel="env steps", ylabel="greedy return (100 episodes)",
           title="DQN on gymnax CartPole-v1 (band: min-max over seeds)")  # fmt: skip
    ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--learners", nargs="+", default=["ours", "rejax"], choices=["ours", "rejax"])
    p.add_argument("--steps", type=int, default=100_000)
    p.add_argument("--eval-every", type=int, default=5_000)
    p.add_argument("--seeds", type=int, default=1)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--lr", type=float, default=5e-4)
    p.add_argument("--batch", type=int, default=64)
    p.add_argument("--buffer", type=int, default=50_000)
    p.add_argument("--learning-starts", type=int, default=1_000)
    p.add_argument("--target-period", type=int, default=500)
    p.add_argument("--eps-episodes", type=int, default=200)
    p.add_argument("--rejax-eps-fraction", type=float, default=0.2)
    p.add_argument("--plot", action="store_true", help="write docs/figures/cartpole_*")
    a = p.parse_args()
    out = {
        "device": str(jax.devices()[0].device_kind),
        "versions": {k: version(k) for k in ("jax", "gymnax", "optax", "flax")},
        "config": vars(a),
        "results": {},
    }
    runners = {"ours": run_ours, "rejax": run_rejax}
    for name in a.learners:
        out["results"][name] = runners[name](a)
    print(json.dumps(out))
    if a.plot:
        FIG.mkdir(parents=True, exist_ok=True)
        old = FIG / "cartpole_curves.json"
        if old.is_file():  # learners run separately: keep the other's curve
            prev = json.loads(old.read_text())["results"]
            out["results"] = {**{k: v for k, v in prev.items() if k not in out["results"]},
                              **out["results"]}  # fmt: skip
        (FIG / "cartpole_curves.json").write_text(json.dumps(out, indent=1) + "\n")
        plot(out, FIG / "cartpole_dqn.png")


if __name__ == "__main__":
    main()
