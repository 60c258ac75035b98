"""The facing study (the DSOM paper's Figs. 4 and 5) as values of the generic preset.

:func:`build_facing` takes the study's flat keys and builds through the generic preset's parts
(``launch/generic_preset.py``): a facing task, a learner, a :class:`TrainStatic`, and the
``data`` and ``eval`` slots of ``experiments/facing/slots.py``. :data:`ALIASES` names the
generic key each flat key stands for, :data:`FACING` the study's values where they differ from
the components' defaults (which stay the one place each default lives), and :data:`DERIVED` the
few keys of the study's own that choose between tables:

* ``regime="fixed"`` -- the paper's: a set of transitions recorded once (the ``data`` table,
  kind ``facing_samples``: in MJX, or on the perception table; the recording policy is the key
  ``collect``), reused; each iteration is one update on one sample drawn uniformly among those
  whose action the learner currently allows (DSOM-Q's developmental mask). A set without a
  rewarded transition under the run's threshold is refused before compile
  (``trainer.info.validate``);
* ``regime="online"`` -- the robot acts in the simulator, one update per move; the simulator
  is the perception table (``sim="table"``, cheap) or the full MJX task (``sim="mjx"``).
* ``n_iterations`` and ``eval_every`` are ``train.n_chunks * train.steps_per_chunk`` and
  ``train.steps_per_chunk``; ``n_episodes > 0`` sets the report's episodic epsilon schedule
  (``train.exploration``); ``perception="grow"`` is ``task.stripes = 5`` with DSOM-Q's outer
  dims masked until ``learner.n_p`` (``learner.dim_growth``).

Every ``eval_every`` iterations the greedy policy is scored with the paper's protocol on the
perception table (the ``eval`` table, kind ``facing_paper``: 42 start angles, at most 12
moves, turn noise ``eval.noise_w``), logged as ``eval/success`` (the primary metric),
``eval/reward_per_move`` and ``eval/success_unique``. The learner is ``"dsom_q"`` (the
paper's) or any registered one, e.g. ``"dqn"`` with an MLP on the retina. The task's
calibration (``calibration``) gives its threshold and turn noise as the hyper defaults.

Scenarios are hyper-parameters (so a sweep vmaps over them): 3 actions is ``n_b = 1e30`` (never), 5
actions ``n_b = 0`` (grown at init, ``eps_l_after = eps_l``), developmental ``n_b = N_B`` with
``eps_l -> eps_l_after``; see :func:`scenario_hyper`.

Perceptual growth: ``perception="grow"`` renders the 5-stripe retina (``tasks.facing.RETINA5``:
the paper's 3 stripes plus +-28 deg) everywhere -- table, sample sets, evaluation -- and gives
DSOM-Q the outer dims masked until ``learner.n_p`` (3 stripes: ``n_p = 1e30``; 5 from the
start: ``n_p = 0``), so growth, like the motor one, is a traced hyper-parameter of one compile.
``stripes=5`` alone gives the learner all 5 stripes from the start (any learner).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from homing_jax.engine.trainer import PresetInfo, Trainer, TrainHyper
from homing_jax.learners.dsom_q import DSOMQHyper
from homing_jax.tasks import facing as fc

REGIMES = ("fixed", "online")
NEVER = 1e30  # an n_b no run reaches: 3 actions throughout (finite, as every override must be)
SIMS = ("table", "mjx")

ALIASES: dict[str, str] = {
    "learner": "learner.name",
    "calibration": "task.calibration",
    "max_moves": "task.max_steps",
    "stripes": "task.stripes",
    "table_step_deg": "eval.step_deg",  # and task.step_deg when the table is the simulator
    "samples": "data.source",
    "collect": "data.collect",
    "n_samples": "data.n_samples",
    "sample_seed": "data.seed",
    "n_sample_sets": "data.n_sets",
    "eval_repeats": "eval.repeats",
    "eval_replicate": "eval.replicate",
    "n_envs": "train.n_envs",
    "stack": "train.stack",
    "replay_size": "train.replay_size",
    "batch_size": "train.batch_size",
    "learning_starts": "train.learning_starts",
    "scan_unroll": "train.scan_unroll",
    "name": "train.name",
}
"""Flat key of a facing preset -> the generic key it stands for (the task factories',
``experiments/facing/slots.py``'s and :class:`TrainStatic`'s keywords)."""

DERIVED: dict[str, Any] = {
    "regime": "fixed",
    "sim": "table",
    "n_iterations": 20_000,
    "eval_every": 1000,
    "n_episodes": 0,
    "perception": "fixed",
}
"""The study's own keys (see the module docstring) and their defaults: each chooses between
tables rather than standing for one generic key."""

FACING: dict[str, Any] = {
    "learner": "dsom_q",
    "calibration": fc.DEFAULT_CALIBRATION,
    "replay_size": 2000,
    "learning_starts": 200,
    "name": "facing",
}
"""The facing presets' values (flat keys) where they differ from the components' defaults."""


def _put(tables: dict[str, Any], path: str, value: Any) -> None:
    head, *rest = path.split(".")
    node = tables.setdefault(head, {})
    for part in rest[:-1]:
        node = node.setdefault(part, {})
    node[rest[-1]] = value


def to_tables(**flat: Any) -> dict[str, dict[str, Any] | None]:
    """The generic preset's ``task`` / ``learner`` / ``train`` / ``data`` / ``eval`` tables of
    the flat keys (over :data:`FACING` and :data:`DERIVED`; other keys are the learner's own
    static fields, e.g. DSOM-Q's ``n_units``).

    Raises:
        ValueError: unknown regime/sim/perception; a data key (``collect``, ``samples``, ...)
            in the online regime or ``sim`` in the fixed one (it would not act); ``stripes``
            other than 5 with ``perception="grow"``; ``n_iterations`` not a positive multiple
            of ``eval_every``.
    """
    kw = {**DERIVED, **FACING, **flat}
    own = {k: kw.pop(k) for k in DERIVED}
    regime, sim, perception = own["regime"], own["sim"], own["perception"]
    n_iterations, eval_every = own["n_iterations"], own["eval_every"]
    if regime not in REGIMES:
        raise ValueError(f"regime must be one of {REGIMES}, got {regime!r}")
    if sim not in SIMS:
        raise ValueError(f"sim must be one of {SIMS}, got {sim!r}")
    if perception not in ("fixed", "grow"):
        raise ValueError(f"perception must be 'fixed' or 'grow', got {perception!r}")
    if eval_every < 1 or n_iterations < 1 or n_iterations % eval_every:
        raise ValueError(
            f"n_iterations ({n_iterations}) must be a positive multiple of eval_every "
            f"({eval_every} >= 1)"
        )
    data_keys = [k for k in flat if ALIASES.get(k, "").startswith("data.")]
    if regime == "online" and data_keys:
        raise ValueError(
            f"{', '.join(data_keys)} does not act: the online regime records no sample set "
            "(the learner acts itself); leave it unset or use regime='fixed'"
        )
    if regime == "fixed" and "sim" in flat:
        raise ValueError(
            "sim does not act: the fixed regime trains on a recorded sample set (its source "
            "is samples=); leave sim unset or use regime='online'"
        )
    tables: dict[str, Any] = {
        "task": {},
        "learner": {},
        "train": {"eval_in_chunk": True},
        "eval": {"name": "facing_paper"},
    }
    if regime == "fixed":
        tables["data"] = {"name": "facing_samples"}
    for key, value in kw.items():
        _put(tables, ALIASES.get(key, f"learner.{key}"), value)
    task, train = tables["task"], tables["train"]
    online_mjx = regime == "online" and sim == "mjx"
    task["name"] = "facing" if online_mjx else "facing_table"
    if perception == "grow":
        if tables["learner"]["name"] != "dsom_q":
            raise ValueError(
                f"perceptual growth needs the dsom_q learner, got {tables['learner']['name']!r}"
            )
        if task.get("stripes", 5) != 5:
            raise ValueError(f"perception='grow' renders 5 stripes; stripes={task['stripes']}")
        task["stripes"] = 5
        tables["learner"] = {"dim_growth": fc.OUTER_CLONES, **tables["learner"]}
    if online_mjx:  # the MJX task takes its retina, the table its stripes and yaw step
        stripes = task.pop("stripes", 3)
        task["retina"] = fc.RETINA5 if stripes == 5 else fc.RETINA3
    elif "table_step_deg" in flat:
        task["step_deg"] = flat["table_step_deg"]
    train["steps_per_chunk"] = eval_every
    train["n_chunks"] = n_iterations // eval_every
    if own["n_episodes"] > 0:
        train["exploration"] = {
            "strategy": "episodic",
            "n_episodes": own["n_episodes"],
            "count_only_successes": False,
        }
    return tables


def scenario_hyper(
    scenario: str, eps_l: float = 0.1, eps_l_after: float | None = None, n_b: float = 5000.0
) -> DSOMQHyper:
    """DSOM-Q hyper-parameters of a paper scenario, its other values at the paper's.

    Args:
        scenario: ``"3"`` (3 actions), ``"5"`` (5 actions from the start) or ``"dev"``
            (3 actions, the 2 slow turns added at ``n_b``).
        eps_l: Q learning rate (before growth for ``"dev"``).
        eps_l_after: learning rate after growth (``"dev"`` only; default ``eps_l``).
        n_b: growth iteration of ``"dev"``.
    """
    nb = {"3": NEVER, "5": 0.0, "dev": n_b}
    if scenario not in nb:
        raise KeyError(f"unknown scenario {scenario!r}; known: {', '.join(nb)}")
    after = eps_l if (scenario != "dev" or eps_l_after is None) else eps_l_after
    return DSOMQHyper(eps_l=eps_l, eps_l_after=after, n_b=nb[scenario])


def build_facing(**flat: Any) -> Trainer:
    """A facing training program of flat keys (:data:`ALIASES`, :data:`DERIVED`; see the
    module docstring), built through the generic preset's parts.

    Args:
        regime: ``"fixed"`` (a sample set) or ``"online"``.
        sim: online simulator, ``"table"`` or ``"mjx"``.
        learner: registered learner name (``"dsom_q"``, ``"dqn"``, ...).
        samples: source of the fixed set, ``"mjx"`` or ``"table"``.
        n_samples: transitions per fixed set.
        sample_seed: the recording seed of the first fixed set.
        collect: the policy that recorded the fixed set (``experiments/facing/collect.py``:
            ``"uniform"``, ``"rule"`` -- eps-greedy 0.25 around the hand-made 5-action rule,
            ``"learner"`` -- the learner's own eps-greedy 0.25 while it learns online); None:
            ``DEFAULT_COLLECT`` for the calibrations with their own sets (``paper_rule``),
            ``"uniform"`` for the earlier ones. Refused in the online regime (no set).
        n_sample_sets: independently collected sets (seeds ``sample_seed``,
            ``sample_seed + 1``, ...), all held by the program; the traced ``data.index``
            chooses a run's set, so a sweep spreads seeds over data sets in one compile.
        n_iterations: learner updates per run (a multiple of ``eval_every``).
        eval_every: iterations between evaluations (paper: 1000).
        eval_repeats: noisy test episodes per start angle.
        eval_replicate: score each test twice on independent episodes (metric
            ``eval/success_replicate``): the measured test-noise floor.
        max_moves: moves per episode (paper: 12).
        calibration: rewarded zone and evaluation noise (``tasks/facing.py::CALIBRATIONS``).
        table_step_deg: yaw step of the perception table.
        scan_unroll: iterations per step of the chunk's scan.
        n_envs: robots (online) or transitions per iteration (fixed).
        stack, replay_size, batch_size, learning_starts: for replay learners (DQN).
        n_episodes: > 0 sets the report's episodic epsilon schedule over that many episodes
            (online replay learners); 0 leaves exploration to the learner.
        stripes: retina stripes, 3 (the paper's) or 5 (plus the +-28 deg outer ones); the
            reward reads the centre 3 either way.
        perception: ``"fixed"`` or ``"grow"`` (5 stripes, the outer two opened at the traced
            ``learner.n_p``; ``dsom_q`` only).
        name: run name.
        **learner_static: static fields of the learner (DSOM-Q: ``n_units``, ``topology``,
            ...; DQN: ``network``, ``network_kwargs``, ...).

    Raises:
        ValueError: see :func:`to_tables`. ``trainer.info.validate`` (called by the launcher
            before compiling) raises ValueError for a run whose sample set holds no rewarded
            transition under its threshold.
    """
    from homing_jax.launch.generic_preset import (
        bind,
        generic_parts,
        generic_slots,
        with_data_source,
    )

    tables = to_tables(**flat)
    data, evaluation = tables.get("data"), tables["eval"]
    train = with_data_source(tables["train"], data)
    task, agent, static = generic_parts(tables["task"], tables["learner"], train)
    fixed, evaluator = generic_slots(task, data, evaluation)
    info = PresetInfo(
        static_keys=frozenset({*ALIASES, *DERIVED}),
        static_defaults=_values(tables, flat),
        builder=build_facing,  # its Args: document the keys (`homing-jax show`)
    )
    return bind(task, agent, static, fixed, evaluator, info)


def _values(tables: Mapping[str, Any], flat: Mapping[str, Any]) -> dict[str, Any]:
    """The flat keys' values a program runs with: each aliased key's entry in ``tables``, else
    the default of the component that declares it (``homing-jax show``)."""
    import dataclasses
    import inspect

    from homing_jax.engine.trainer_types import TrainStatic
    from homing_jax.experiments.facing import slots
    from homing_jax.experiments.facing.table import make_facing_table

    def params(fn) -> dict[str, Any]:
        return {p.name: p.default for p in inspect.signature(fn).parameters.values()}

    declared: dict[str, Mapping[str, Any]] = {
        "task": params(make_facing_table),
        "data": params(slots.facing_samples),
        "eval": params(slots.paper_test),
        "train": {f.name: f.default for f in dataclasses.fields(TrainStatic)},
        "learner": {},
    }
    task = dict(tables["task"])
    if "retina" in task:  # the MJX task's retina stands for its stripes
        task["stripes"] = len(task.pop("retina").positions)
    out = {**DERIVED, **flat}
    for key, path in ALIASES.items():
        head, field = path.split(".", 1)
        table = task if head == "task" else (tables.get(head) or {})
        out[key] = table.get(field, declared[head].get(field))
    return out


def facing_hyper(trainer: Trainer, **scenario: Any) -> TrainHyper:
    """The trainer's defaults (the task's are its calibration's threshold and turn noise) with
    a paper scenario."""
    hyper = trainer.default_hyper()
    return hyper.replace(learner=scenario_hyper(**scenario)) if scenario else hyper
