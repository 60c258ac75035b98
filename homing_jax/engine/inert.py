"""The inert-key rule: which hyper keys a trainer never reads, each with the setting to change.

A key is *inert* when a static setting (or, where a value decides, another hyper value) makes
the program ignore it; sweeping it would repeat one result under several names. Each component
declares what it causes (``homing_jax/contract.py``):

* the learner (capability ``inert_hyper``): e.g. DQN's ``tau`` under hard target copies;
* the task (capability ``inert_hyper``): e.g. the reward weights its reward does not read;
* the exploration schedule (``ExplorationStatic.inert_hyper``): the per-action decay under
  the ``episodic`` strategy;
* the trainer itself, gathered here: ``adaptive_lr`` writes the learner's learning rate every
  move (and without it the schedule's ``lr_*`` fields are unread); an exploration schedule
  replaces the learner's own epsilon; a fixed data set never acts (the learner's epsilon) and
  reads of the task hyper only what ``relabel`` and the evaluator read; one data set makes
  ``data.index`` moot.

:func:`inert_hyper` returns dotted key -> reason for a built trainer; the launcher
(``launch/overrides.py``) refuses an override of any such key before compiling.
"""

from __future__ import annotations

from typing import Any

from homing_jax.engine.loop import hyper_leaves


def _prefixed(prefix: str, d: dict[str, str]) -> dict[str, str]:
    return {f"{prefix}.{k}": v for k, v in d.items()}


def inert_hyper(trainer: Any, hyper: Any | None) -> dict[str, str]:
    """Dotted hyper keys ``trainer`` (an :class:`~homing_jax.engine.trainer.Trainer`) never
    reads -> the reason, naming the setting to change. With ``hyper`` None only what the
    static config causes; with a hyper also what its values cause (DSOM-Q: ``n_b <= 0`` grows
    at init, so ``eps_l`` is unread)."""
    st = trainer.static
    parts = trainer.default_hyper() if hyper is None else hyper
    lc, tc = trainer.learner_contract, trainer.task_contract
    names = lc.names
    out: dict[str, str] = {}
    if "inert_hyper" in lc.capabilities:
        out.update(_prefixed("learner", trainer.learner.inert_hyper(hyper and hyper.learner)))
    if "inert_hyper" in tc.capabilities:
        out.update(_prefixed("task", trainer.task.inert_hyper(hyper and hyper.task)))
    if st.adaptive_lr and names.lr is not None:
        key = f"learner.{names.lr}"
        out[key] = f"{key} is set every move by adaptive_lr=true; set adaptive_lr=false to sweep it"
    if st.exploration is not None:
        out.update(_prefixed("exploration", st.exploration.inert_hyper()))
        if not st.adaptive_lr:
            for f in ("lr_lo", "lr_hi", "count_decay"):
                out[f"exploration.{f}"] = (
                    f"exploration.{f} feeds only the adaptive learning rate and adaptive_lr="
                    "false; set adaptive_lr=true to sweep it"
                )
        if names.epsilon is not None and st.data == "env":
            key = f"learner.{names.epsilon}"
            out[key] = (
                f"{key} is replaced every move by the exploration schedule's epsilon "
                f"(strategy='{st.exploration.strategy}'); sweep exploration.eps_start or "
                "exploration.eps_end instead"
            )
    if st.data == "dataset":
        if names.epsilon is not None:
            key = f"learner.{names.epsilon}"
            out[key] = (
                f"{key} is never used: data='dataset' trains on a fixed set (no acting) "
                "and the evaluation is greedy"
            )
        ev = trainer._evaluator
        ev_reads = None if ev is None else ev.task_reads
        if ev_reads is not None:  # the evaluator declares what it reads; else it may read any
            read = set(tc.relabel_reads) | set(ev_reads)
            for key in hyper_leaves(parts.task):
                if key.split(".")[0] not in read and f"task.{key}" not in out:
                    out[f"task.{key}"] = (
                        f"task.{key} is read only when the task steps, and data='dataset' "
                        f"never steps it (relabel reads {sorted(tc.relabel_reads)}, the "
                        f"evaluator {sorted(ev_reads)}); use the online regime to sweep it"
                    )
        if trainer.n_datasets == 1:
            out["data.index"] = (
                "data.index picks one of several fixed data sets and this trainer holds one; "
                "hold more (n_sample_sets) to sweep it"
            )
    return out


def run_updates(trainer: Any) -> int:
    """Learner updates in one run: every move of every robot (or every drawn transition) for
    an online learner, one per move for a replay learner."""
    st = trainer.static
    per_move = st.n_envs if trainer.learner.update_mode == "online" else 1
    return int(st.n_chunks) * int(st.steps_per_chunk) * int(per_move)


def unreached_hyper(trainer: Any, hyper: Any) -> dict[str, str]:
    """Growth points (learner capability ``growth_points``) at or past the run's last update
    -> why: the change they schedule never happens in this run, so the run equals one without
    it (e.g. the developmental case equals 3 actions)."""
    if "growth_points" not in trainer.learner_contract.capabilities:
        return {}
    n = run_updates(trainer)
    out = {}
    for field, at in trainer.learner.growth_points(hyper.learner).items():
        if at >= n:
            out[f"learner.{field}"] = (
                f"learner.{field} = {at:g} is at or past this run's {n:,} updates, so the "
                "growth it schedules never happens (the run is the one without it); lower "
                f"learner.{field} or lengthen the run (n_iterations / n_chunks)"
            )
    return out


def inert_static(trainer: Any) -> dict[str, str]:
    """``TrainStatic`` fields this trainer never reads -> the reason (the inert-key rule for
    static keys: a preset key of the same name, or ``train.<field>``, is refused); fields of
    its exploration config as ``exploration.<field>``."""
    st, name = trainer.static, type(trainer.learner).__name__
    out: dict[str, str] = {}
    if trainer.replay_static is None:
        why = (
            f"is read only with a replay ring, and {name} (update_mode="
            f"'{trainer.learner.update_mode}', data='{st.data}') has none"
        )
        for f in ("replay_size", "learning_starts", "n_step", "random_warmup"):
            out[f] = f"{f} {why}"
        if trainer.learner.update_mode == "online":
            out["batch_size"] = f"batch_size {why}"
    if st.exploration is not None:
        for f, why in st.exploration.inert_static().items():
            out[f"exploration.{f}"] = why
    if st.exploration is not None and st.exploration.strategy == "linear_steps":
        out["stop_at_budget"] = (
            "stop_at_budget counts episodes, and strategy='linear_steps' counts env steps "
            "(its schedule ends with the run); use an episodic strategy to stop at a budget"
        )
    if not st.resample_layouts:
        out["resample_pool"] = "resample_pool is read only with resample_layouts=true"
    if trainer._evaluator is not None:
        ev = type(trainer._evaluator.obj).__name__
        out["eval_episodes"] = f"eval_episodes is read only by the task's own test, not by {ev}"
    return out
