"""The sweep's early stop at the counted-episode budget, and its plain progress line.

A trainer built with ``stop_at_budget`` freezes learning once a run has counted its
``exploration.n_episodes`` episodes (``training_done`` = 1); further chunks only act. The
launcher (:mod:`homing_jax.launch.sweep`) therefore stops a batch as soon as every real run of
it has spent its budget, after that chunk's checkpoint, and writes
``ckpt/gXXX_bYYY_budget.json`` (the chunk it stopped at): a resume treats the batch as finished,
and the results pad its metrics to the longest batch of its group by repeating the last point
(``io.summary.pad_points``). Each checkpoint also prints one plain line (time, chunk, env steps,
counted episodes, training success: mean [min, max] over the batch's runs) that a log file of a
background run can be read by.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from homing_jax.engine.trainer_types import program_parts
from homing_jax.errors import UserError
from homing_jax.io.checkpoint import atomic_write_bytes


def _budget_file(store, g, b: int) -> Path:
    return store.root / "ckpt" / f"g{g.index:03d}_b{b:03d}_budget.json"


def chunks_done(store, g, b: int) -> int:
    """Chunks done by a batch; all of them once it stopped at its budget at its last unit."""
    done, path = store.chunks_done(g.index, b), _budget_file(store, g, b)
    if path.is_file() and json.loads(path.read_text()).get("chunk") == done:
        return g.trainer.n_chunks
    return done


def budget_spent(tr, metrics: dict, n_real: int) -> bool:
    """With the trainer's ``stop_at_budget``, every real run of the batch has counted its
    ``n_episodes`` (``training_done``): its learning is frozen, so more chunks only act."""
    st = program_parts(tr).static
    if not getattr(st, "stop_at_budget", False) or "training_done" not in metrics:
        return False
    return bool(np.min(np.asarray(metrics["training_done"])[:n_real, -1]) >= 1.0)


def mark_budget_spent(store, g, b: int, chunk: int) -> None:
    # resume treats the batch as finished (its newest unit is at ``chunk``); results pad it
    if store.writer:
        doc = {"chunk": chunk, "n_chunks": g.trainer.n_chunks, "reason": "stop_at_budget"}
        atomic_write_bytes(_budget_file(store, g, b), json.dumps(doc).encode())


def progress_line(
    g,
    b: int,
    k: int,
    n: int,
    m: dict,
    n_real: int,
    quiet: bool,
    spent: bool,
    metric: str | None = None,
) -> None:
    """One plain line per checkpoint on stdout (readable in a log file; the bar is not): the
    chunk, the iterations done, the env steps and counted episodes where the run has them, and
    the primary ``metric`` (else ``success_rate``), each mean [min, max] over the runs."""
    if quiet:
        return

    def last(name):
        return np.asarray(m[name])[:n_real, -1] if name in m else None

    parts = [f"group {g.index} batch {b}: chunk {k}/{n}"]
    per_chunk = g.trainer.iterations_per_chunk  # the loop contract's
    if per_chunk:
        parts.append(f"iterations {k * per_chunk:,}")
    names = ["env_steps", "counted_episodes", metric if metric in m else "success_rate"]
    for name in dict.fromkeys(names):
        v = last(name)
        if v is None or (name != names[-1] and not np.any(v)):  # a data-set study: no env
            continue
        parts.append(f"{name} {np.mean(v):.4g} [{np.min(v):.4g}, {np.max(v):.4g}]")
    if spent:
        parts.append("budget spent by every run" + (": stopping" if k < n else ""))
    print(f"[{time.strftime('%H:%M:%S')}] " + "; ".join(parts), flush=True)


def check_learning_starts(trainer: Any) -> None:
    """Refuse a replay trainer whose ``learning_starts`` its run's transitions never reach.

    Raises:
        UserError: more than ``min(n_envs x steps_per_chunk x n_chunks, replay_size)``.
    """
    parts = program_parts(trainer)
    st = parts.static
    if parts.replay_static is None or not getattr(st, "updates_per_step", 0):
        return
    most = min(st.n_envs * st.steps_per_chunk * trainer.n_chunks, st.replay_size)
    if st.learning_starts > most:
        raise UserError(
            f"learning_starts = {st.learning_starts} is never reached: the run stores at most "
            f"{most} transitions (n_envs x steps_per_chunk x n_chunks = {st.n_envs} x "
            f"{st.steps_per_chunk} x {trainer.n_chunks}, replay_size = {st.replay_size}), "
            "so no update would run"
        )
