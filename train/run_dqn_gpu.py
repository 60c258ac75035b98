"""GPU-scale DQN homing study, budgeted by wall clock: try to beat the report in one command.

Stages (``--stages``, in this order; each one compiles once (AOT), then trains in chunks with a
greedy 100-episode test every ``--eval-every`` chunks, until ``--target`` or ``--budget-s``):

1. ``room8``: preset ``dqn_fast`` in room8 (report: 100/100);
2. ``partitions``: ``dqn_fast`` in room10_partitions, from the room8 params with ``--transfer``
   (report: 63/100 retrained, 52/100 for the room8 model);
3. ``layouts``: ``dqn_fast`` in room10_partitions with ``layouts=True`` (every robot its own
   procedural room, ``tasks/layouts.py``); room8 and house are scenes it never trained in.

After its loop every stage saves its params (``<stage>_params.msgpack``) and tests them in
room8, room10_partitions and house (``evaluate_in_scene``: 60/100/100 moves, 100 episodes).
``summary.json`` (written atomically after every greedy test and every stage) holds the config,
compile times, histories, time to 0.95/0.99 greedy success, final tests and the device;
``curves.png`` plots greedy success against training wall-clock seconds (compile and tests
excluded). ``--total-s`` guards the whole run (stages are cut or skipped, keeping
``--reserve-s`` for the final tests), so a cut run keeps every finished stage::

    python train/run_dqn_gpu.py --obs lidar --n-envs 1024 --budget-s 100,130,130 \\
        --total-s 520 --out results/dqn_gpu                         # one GPU, ~9 min
    python train/run_dqn_gpu.py --stages partitions --transfer --out results/dqn_gpu
    python train/run_dqn_gpu.py --obs lidar --n-envs 16 --budget-s 20 --eval-every 2 \\
        --steps-per-chunk 20 --set replay_size=20000 --set learning_starts=500 \\
        --set n_episodes=300 --total-s 3000 --out results/dqn_gpu_cpu   # CPU smoke run
    python train/run_dqn_gpu.py --plot-only results/dqn_gpu/summary.json
    python train/run_dqn_gpu.py --stages partitions --obs lidar_pose --n-envs 1 \
        --set replay_size=1000 --set 'network_kwargs={"hidden_sizes":[256,256]}' \
        --test-only train/models/partitions_lidar_pose_mlp256.msgpack \
        --out results/test_pose      # the committed 97/100 model's tests (~70 s on 2 CPU cores)

``--obs``: ``lidar`` (MLP), ``lidar_pose`` (MLP; ``lidar`` plus the odometry pose, so a fixed
room's routes around partitions can be learned), ``state`` (MLP) or ``camera_lidar`` (CNN,
stack 4); see ``homing_jax/tasks/homing.py``.

``--set [STAGE:]KEY=VALUE`` passes overrides to ``presets.resolve`` (static fields such as
``replay_size`` or dotted hyper keys such as ``dqn.gamma``; a JSON object or list value such as
``network_kwargs={"hidden_sizes":[256,256]}``), for all stages or one. The
periodic greedy test runs in the stage's training scene (for ``layouts``: the fixed
room10_partitions). Compiled programs go to a persistent XLA cache (``--jax-cache``), so later
stages reuse the test programs of the first.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import tempfile
import time
from pathlib import Path

import jax

from homing_jax.cli import parse_value
from homing_jax.learners.dqn import params_to_bytes
from homing_jax.training import presets
from homing_jax.training.evaluate import evaluate_in_scene
from homing_jax.training.loop import as_arrays

MAX_STEPS = {"room8": 60, "room10_partitions": 100, "house": 100}
STAGES = {  # stage -> (training scene, extra static overrides)
    "room8": ("room8", {}),
    "partitions": ("room10_partitions", {}),
    "layouts": ("room10_partitions", {"layouts": True}),
}
NETWORK = {"state": "mlp", "lidar": "mlp", "lidar_pose": "mlp", "camera_lidar": "nature_cnn"}
REPORT = {"report room8": 1.0, "report partitions retrain": 0.63,
          "report room8 model in partitions": 0.52}  # fmt: skip
LEVELS = (0.95, 0.99)


def _value(s: str):
    """A ``--set`` value, read as the CLI reads ``key=value`` (:func:`homing_jax.cli.parse_value`:
    TOML, else JSON such as ``network_kwargs={"hidden_sizes":[256,256]}``, else the string)."""
    try:
        return parse_value(s)
    except ValueError as e:
        raise SystemExit(f"--set: {e}") from None


def _sets(items: list[str]) -> dict[str, dict]:
    """``[STAGE:]KEY=VALUE`` items -> {stage or '*': {key: value}}."""
    out: dict[str, dict] = {}
    for item in items:
        key, sep, val = item.partition("=")
        if not sep:
            raise SystemExit(f"--set needs KEY=VALUE, got {item!r}")
        stage, _, k = key.rpartition(":")
        if stage and stage not in STAGES:
            raise SystemExit(f"--set {item!r}: unknown stage {stage!r} (known: {list(STAGES)})")
        out.setdefault(stage or "*", {})[k.strip()] = _value(val)
    return out


def stage_overrides(a, stage: str, out: Path) -> dict:
    """The ``presets.resolve`` overrides of one stage (CLI flags, then ``--set``)."""
    scene, extra = STAGES[stage]
    ov = {"scene": scene, "n_envs": a.n_envs, "obs": a.obs, "network": NETWORK[a.obs],
          "stack": 4 if a.obs == "camera_lidar" else 1, "steps_per_chunk": a.steps_per_chunk,
          "eval_episodes": a.eval_episodes, **extra}  # fmt: skip
    if a.updates_per_step is not None:
        ov["updates_per_step"] = a.updates_per_step
    if a.batch_size is not None:
        ov["batch_size"] = a.batch_size
    if stage == "partitions" and a.transfer:  # the Table 2 schedule: little exploration
        path = out / "room8_params.msgpack"
        if not path.exists():
            raise SystemExit(f"--transfer: {path} not found (run the room8 stage first)")
        ov.update({"init_params_path": str(path), "exploration.eps_start": 0.1,
                   "exploration.eps_end": 0.01})  # fmt: skip
    sets = _sets(a.set)
    return {**ov, **sets.get("*", {}), **sets.get(stage, {})}


def write_json(path: Path, obj) -> None:
    """Write ``obj`` as JSON atomically (tmp file + ``os.replace``)."""
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(obj, indent=1, default=str))
    os.replace(tmp, path)


def plot_curves(summary: dict, path: Path) -> None:
    """Greedy success vs training wall-clock s, one line per stage, report levels dashed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9, 4.2))
    for name, st in summary.get("stages", {}).items():
        h = st.get("history", [])
        if h:
            ax.plot([r["train_s"] for r in h], [r["success"] for r in h], "o-", ms=3,
                    label=f"{name} (test in {st['scene']})")  # fmt: skip
    for (label, level), c in zip(REPORT.items(), ("k", "tab:gray", "tab:brown"), strict=True):
        ax.axhline(level, ls="--", lw=1, color=c, label=f"{label}: {level:.2f}")
    ax.set_xlabel("training wall-clock s (compile and greedy tests excluded)")
    ax.set_ylabel("greedy success (100 episodes)")
    ax.set_ylim(-0.02, 1.05)
    ax.set_xlim(left=0)
    ax.set_title(f"DQN homing, {summary.get('config', {}).get('obs', '?')} obs, "
                 f"{summary.get('device', '?')}", fontsize=9)  # fmt: skip
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.tight_layout()
    tmp = path.with_name(path.stem + ".tmp.png")
    fig.savefig(tmp, dpi=120)
    plt.close(fig)
    os.replace(tmp, path)


def run_stage(stage: str, a, out: Path, summary: dict, t_start: float, reserve_s: float):
    """Compile, train with periodic greedy tests, save params, run the final tests."""
    ov = stage_overrides(a, stage, out)
    trainer, hyper, _, _ = presets.resolve("dqn_fast", ov)
    hyper = as_arrays(hyper)
    rec = {"scene": STAGES[stage][0], "overrides": ov, "history": [], "status": "compiling",
           "static": dataclasses.asdict(trainer.static),
           "time_to": {str(v): None for v in LEVELS}}  # fmt: skip
    summary["stages"][stage] = rec
    key = jax.random.PRNGKey(a.seed)
    t0 = time.perf_counter()
    init = jax.jit(trainer.init).lower(key, hyper).compile()
    carry = init(key, hyper)
    chunk = ev = None  # --test-only (max_chunks 0): nothing to train, no periodic test
    if a.max_chunks > 0:
        chunk = jax.jit(trainer.run_chunk, donate_argnums=0).lower(carry, hyper).compile()
    t1 = time.perf_counter()
    if a.max_chunks > 0:
        ev = jax.jit(trainer.evaluate).lower(carry.learner, hyper, key).compile()
    rec["compile_s"] = {"train": round(t1 - t0, 2), "eval": round(time.perf_counter() - t1, 2)}
    print(json.dumps({"stage": stage, "compile_s": rec["compile_s"]}), flush=True)

    left = a.total_s - (time.perf_counter() - t_start) - reserve_s
    budget = min(a.budget[stage], left)
    rec.update(status="training", budget_s=round(budget, 1))
    t_train = t_eval = 0.0
    m = None
    i, stop = -1, "max_chunks"
    for i in range(a.max_chunks):
        tc = time.perf_counter()
        carry, m = chunk(carry, hyper)
        m = jax.device_get(m)  # waits for the chunk
        t_train += time.perf_counter() - tc
        over = t_train + t_eval >= budget
        if (i + 1) % a.eval_every and not over and i + 1 < a.max_chunks:
            continue
        te = time.perf_counter()
        e = jax.device_get(ev(carry.learner, hyper, jax.random.PRNGKey(1000 + i)))
        t_eval += time.perf_counter() - te
        row = {"chunk": i, "train_s": round(t_train, 2), "env_steps": float(m["env_steps"][-1]),
               "success": round(float(e["success_rate"]), 4),
               "collision": round(float(e["collision_rate"]), 4),
               "spl": round(float(e["spl"]), 4),
               "train_success": round(float(m["success_rate"][-1]), 4),
               "epsilon": round(float(m["epsilon"][-1]), 4), "loss": round(float(m["loss"][-1]), 5),
               "wall_s": round(time.perf_counter() - t_start, 1)}  # fmt: skip
        rec["history"].append(row)
        print(json.dumps({"stage": stage, **row}), flush=True)
        for lv in LEVELS:
            if rec["time_to"][str(lv)] is None and row["success"] >= lv:
                rec["time_to"][str(lv)] = {k: row[k] for k in ("chunk", "train_s", "env_steps")}
        rec.update(train_s=round(t_train, 2), eval_s=round(t_eval, 2), chunks=i + 1)
        write_json(out / "summary.json", summary)
        if row["success"] >= a.target:
            stop = "target"
            break
        if over:
            stop = "budget" if budget >= a.budget[stage] else "total_s"
            break
    rec.update(status="testing", stopped=stop, train_s=round(t_train, 2),
               eval_s=round(t_eval, 2), chunks=i + 1,
               env_steps=float(m["env_steps"][-1]) if m is not None else 0.0)  # fmt: skip
    (out / f"{stage}_params.msgpack").write_bytes(params_to_bytes(carry.learner.params))
    rec["params"] = f"{stage}_params.msgpack"
    write_json(out / "summary.json", summary)

    tt = time.perf_counter()
    rec["final_tests"] = {}
    for scene, n in MAX_STEPS.items():
        r = evaluate_in_scene(trainer, carry.learner, scene, n, n_episodes=a.test_episodes,
                              key=jax.random.PRNGKey(10_000 + a.seed))  # fmt: skip
        rec["final_tests"][scene] = {k: round(v, 4) for k, v in r.items()}
        print(json.dumps({"stage": stage, "test_in": scene, **rec["final_tests"][scene]}),
              flush=True)  # fmt: skip
        write_json(out / "summary.json", summary)
    rec.update(status="done", test_s=round(time.perf_counter() - tt, 1))
    return rec


def main() -> None:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    arg = p.add_argument
    arg("--out", default="results/dqn_gpu", help="output folder")
    arg("--stages", default=",".join(STAGES), help="comma list of " + ", ".join(STAGES))
    arg("--obs", default="lidar", choices=list(NETWORK), help="obs (camera_lidar: CNN, stack 4)")
    arg("--n-envs", type=int, default=1024, help="parallel robots")
    arg("--updates-per-step", type=int, help="updates per move of all robots (preset: 2)")
    arg("--batch-size", type=int, help="DQN batch size (preset: 256)")
    arg("--steps-per-chunk", type=int, default=50, help="moves per compiled chunk")
    arg("--eval-every", type=int, default=4, help="chunks between greedy tests")
    arg("--eval-episodes", type=int, default=100, help="episodes per greedy test")
    arg("--test-episodes", type=int, default=100, help="episodes per final test")
    arg("--target", type=float, default=0.99, help="stop a stage at this greedy success")
    arg("--budget-s", default="150", help="s of a stage's train+test loop, or a list: 60,150,150")
    arg("--total-s", type=float, default=540.0, help="s guard of the whole run, compiles included")
    arg("--reserve-s", type=float, default=60.0, help="s kept for a stage's final tests (min)")
    arg("--max-chunks", type=int, default=100_000, help="chunk cap per stage")
    arg("--transfer", action="store_true", help="partitions from room8 params, eps .1 -> .01")
    arg("--set", action="append", default=[], metavar="[STAGE:]KEY=VALUE",
        help="preset override, repeatable: replay_size=20000, layouts:dqn.gamma=0.99")  # fmt: skip
    arg("--seed", type=int, default=0, help="PRNG seed of every stage")
    arg("--jax-cache", default=str(Path(tempfile.gettempdir()) / "homing_jax_xla_cache"),
        help="persistent XLA cache (the final tests recompile nothing); 'none': off")  # fmt: skip
    arg("--plot-only", metavar="SUMMARY_JSON", help="only redraw curves.png next to it")
    arg("--test-only", metavar="PARAMS", help="no training: run the final tests of these params")
    a = p.parse_args()
    if a.test_only:  # the stages' final tests of a saved model (same --obs and network widths)
        if not Path(a.test_only).exists():
            p.error(f"--test-only: {a.test_only} not found")
        a.set.append(f"init_params_path={a.test_only}")
        a.max_chunks = 0
    if a.plot_only:
        src = Path(a.plot_only)
        plot_curves(json.loads(src.read_text()), src.with_name("curves.png"))
        print(src.with_name("curves.png"))
        return
    t_start = time.perf_counter()
    if a.jax_cache.lower() != "none":  # stages share their test programs (same HLO)
        jax.config.update("jax_compilation_cache_dir", a.jax_cache)
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)
    stages = [s.strip() for s in a.stages.split(",") if s.strip()]
    bad = [s for s in stages if s not in STAGES]
    if bad:
        p.error(f"unknown stages {bad}; known: {list(STAGES)}")
    stages = [s for s in STAGES if s in stages]
    budgets = [float(b) for b in a.budget_s.split(",")]
    if len(budgets) not in (1, len(stages)):
        p.error(f"--budget-s: give one value or one per stage ({len(stages)})")
    a.budget = dict(zip(stages, budgets * (len(stages) // len(budgets)), strict=True))
    _sets(a.set)  # fail early on a malformed --set
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    dev = jax.devices()[0]
    summary = {"config": vars(a), "device": f"{dev.platform}: {dev.device_kind}",
               "report": REPORT, "stages": {}}  # fmt: skip
    reserve, last_compile = a.reserve_s, 0.0
    for stage in stages:
        left = a.total_s - (time.perf_counter() - t_start)
        if left < reserve + last_compile + 5.0:
            summary["stages"][stage] = {"scene": STAGES[stage][0], "status": "skipped (total-s)"}
            print(json.dumps({"stage": stage, "skipped": f"{left:.0f} s left"}), flush=True)
            continue
        rec = run_stage(stage, a, out, summary, t_start, reserve)
        reserve = max(reserve, rec["test_s"] + 5.0)
        last_compile = sum(rec["compile_s"].values())
        write_json(out / "summary.json", summary)
        plot_curves(summary, out / "curves.png")
    short = {s: {"time_to": r.get("time_to"), "stopped": r.get("stopped"),
                 "tests": {k: v["success_rate"] for k, v in r.get("final_tests", {}).items()}}
             for s, r in summary["stages"].items()}  # fmt: skip
    print(json.dumps({"summary": short, "wall_s": round(time.perf_counter() - t_start, 1)}))


if __name__ == "__main__":
    main()
