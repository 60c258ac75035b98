"""The one generic trainer: any task x any learner -> a chunked, pure, vmappable program.

``make_trainer(task, learner, static)`` builds, for a task that follows the env protocol
(``tasks/core.py``: ``reset``/``step`` written for one robot, ``num_actions``, ``obs_spec``)
and a learner that follows the learner protocol (``learners/base.py``)::

    carry = trainer.init(key, hyper)                       # robots, learner, replay, schedule
    carry, metrics = trainer.run_chunk(carry, hyper)       # steps_per_chunk iterations
    scores = trainer.evaluate(learner_state, hyper, key)   # greedy test episodes (the task's)

One *iteration* is one move of all ``n_envs`` robots (``data = "env"``) or one draw from a fixed
transition set (``data = "dataset"``, the DSOM paper's regime; ``task.relabel(transition, hyper)``
re-judges a drawn reward)::

    act (epsilon from the exploration schedule, or the learner's own) -> vmapped task.step
    -> replay add / fresh transitions -> frame stacks -> schedule -> learner updates

The task and learner are checked against the contract (``homing_jax/contract.py``) here; the
trainer uses only their declared capabilities and names. The parts are composed, not copied:
frame stacking and the replay ring for ``update_mode = "replay"``; the report's epsilon
strategies and adaptive learning rate when ``exploration`` is set; per-robot procedural
layouts (task capability ``layouts``) when ``layouts`` is set. An online learner
(``update_mode = "online"``) is updated on every robot's fresh transition, in robot order; reset
calls of a ``next_step`` autoreset (no transition) are skipped. Evaluation is the task's,
``task.evaluate(key, policy, hyper, model)``, or an ``evaluator`` passed in: it runs the greedy
:class:`~homing_jax.types.EvalPolicy` the trainer builds from the learner and its frame stack;
with ``eval_in_chunk`` every chunk ends with one evaluation, logged as ``eval/<name>``. Metrics
leave a chunk with a leading axis of length 1 (:mod:`homing_jax.engine.metrics`).
"""

from __future__ import annotations

import operator
from typing import Any

import jax
import jax.numpy as jnp

from homing_jax.contract import check_evaluator, check_learner, check_task
from homing_jax.engine import metrics as tm
from homing_jax.engine.datasets import sorted_dataset
from homing_jax.engine.evaluation import task_evaluator
from homing_jax.engine.inert import inert_hyper
from homing_jax.engine.trainer_types import (
    DataHyper,
    PresetInfo,
    TrainCarry,
    TrainHyper,
    TrainStatic,
    replay_static_for,
    stacked_obs_spec,
)
from homing_jax.engine.updates import learn_dataset, learn_online, learn_replay
from homing_jax.learners import exploration as ex
from homing_jax.learners import replay as rp
from homing_jax.learners.base import UPDATE_MODES
from homing_jax.learners.framestack import framestack_init, framestack_push
from homing_jax.types import EvalPolicy, Transition

Array = jax.Array


class Trainer:
    """A task and a learner bound into one chunked program (see the module docstring).

    Args:
        task, learner: follow the contract (``homing_jax/contract.py``); the learner is built
            for ``stacked_obs_spec(task, stack)``.
        static: the program's static config.
        dataset: the fixed transition set (``data="dataset"``), leading axis ``[N]``, or a
            list of such sets of equal size (the traced ``hyper.data.index`` picks one, so a
            sweep over independently collected sets needs one compile).
        evaluator: a protocol used instead of the task's (``contract.check_evaluator``).
        init_params: bytes of learner params to start from (``learner.load_params``).
        name, primary_metric: run name (default ``static.name``); the ranking metric (None:
            ``eval/<key>`` of the evaluator's declared ``primary_metric``, else success_rate).
        info: what the preset that built it tells the launcher (:class:`PresetInfo`).
    """

    def __init__(
        self,
        task,
        learner,
        static: TrainStatic,
        *,
        dataset: Transition | None = None,
        evaluator: Any = None,
        init_params: bytes | None = None,
        name: str | None = None,
        primary_metric: str | None = None,
        info: PresetInfo | None = None,
    ):
        self.task_contract, self.info = check_task(task), info or PresetInfo()
        self.learner_contract = lc = check_learner(learner)
        if learner.update_mode not in UPDATE_MODES:
            raise ValueError(f"learner update_mode must be one of {UPDATE_MODES}")
        if learner.num_actions != task.num_actions:
            raise ValueError(
                f"learner has {learner.num_actions} actions, the task {task.num_actions}"
            )
        if static.data == "dataset" and dataset is None:
            raise ValueError("data='dataset' needs a dataset of transitions")
        if init_params is not None and "load_params" not in lc.capabilities:
            raise ValueError(f"{type(learner).__name__} cannot load params (no load_params)")
        if static.adaptive_lr and lc.names.lr is None:
            raise ValueError(
                f"adaptive_lr needs a learning rate; {type(learner).__name__} "
                "declares none (hyper_names.lr is None)"
            )
        if learner.update_mode == "replay" and lc.names.gamma is None:
            raise ValueError(
                f"replay learner {type(learner).__name__} declares no discount "
                "(hyper_names.gamma), which replay returns need"
            )
        self.task, self.learner, self.static = task, learner, static
        self._evaluator = None if evaluator is None else check_evaluator(evaluator)
        self.name = name or static.name
        declared = self._evaluator and self._evaluator.primary  # the evaluator's ranking key
        self.primary_metric = primary_metric or (f"eval/{declared}" if declared else "success_rate")
        self._success = self.task_contract.success_metric  # the declared names: metric,
        self._gamma = operator.attrgetter(lc.names.gamma or "gamma")  # hyper fields
        self._lr = None if lc.names.lr is None else operator.attrgetter(lc.names.lr)
        self.n_chunks = static.n_chunks
        self.iterations_per_chunk = static.steps_per_chunk
        self._init_params = init_params
        self.replay_static = None
        if learner.update_mode == "replay" and static.data == "env":
            self.replay_static = replay_static_for(task, static, self.task_contract)
        self.dataset = None if dataset is None else sorted_dataset(dataset, task.num_actions)
        self.n_datasets = 0 if dataset is None else int(self.dataset.counts.shape[0])
        self.model = task.scene.mjx_model if "scene" in self.task_contract.capabilities else None
        if static.layouts is not None:
            self.model = task.layout_base_model(static.layouts)

    # -- hyper and init -----------------------------------------------------------------------

    def default_hyper(self) -> TrainHyper:
        """Defaults of every part (the learner's, the schedule's, the task's, the evaluator's)."""
        ev = self._evaluator  # only one given has traced parameters (the task's: not built here)
        return TrainHyper(
            learner=self.learner.default_hyper(),
            exploration=None if self.static.exploration is None else ex.ExplorationHyper(),
            task=self.task.default_hyper(),
            eval=ev.obj.eval_hyper() if ev is not None and ev.eval_hyper else None,
            data=DataHyper() if self.dataset is not None else None,
        )

    def inert_hyper(self, hyper: TrainHyper | None = None) -> dict[str, str]:
        """Dotted hyper keys this trainer never reads -> why (``engine/inert.py``)."""
        return inert_hyper(self, hyper)

    def learner_state(self, carry: TrainCarry) -> Any:
        """The learner state of ``carry`` (what model checkpoints keep)."""
        return carry.learner

    def init_learner(self, key: Array, hyper: TrainHyper) -> Any:
        """Fresh learner state, with the ``init_params`` loaded when given (transfer)."""
        state = self.learner.init(key, hyper.learner)
        if self._init_params is not None:
            state = self.learner.load_params(state, self._init_params)
        return state

    def init(self, key: Array, hyper: TrainHyper) -> TrainCarry:
        """Reset all robots (env data), an empty replay, a fresh or loaded learner."""
        st = self.static
        k_env, k_net, k_run = jax.random.split(key, 3)
        carry = TrainCarry(
            key=k_run,
            learner=self.init_learner(k_net, hyper),
            iteration=jnp.int32(0),
            totals=jnp.zeros((4,), jnp.float32),
            lr=None if self._lr is None else jnp.asarray(self._lr(hyper.learner), jnp.float32),
        )
        if st.data == "dataset":
            return carry
        layout = None
        if st.layouts is not None:  # its own stream: the other keys stay as without layouts
            layout = self.task.sample_layouts(jax.random.fold_in(key, 0x1A7), st.layouts, st.n_envs)
        model, m_axes = self._model(layout)
        env_state, ts = jax.vmap(self.task.reset, (0, None, m_axes))(
            jax.random.split(k_env, st.n_envs), hyper.task, model
        )
        explore = counted = None
        if st.exploration is not None:
            explore = ex.exploration_init(st.exploration, hyper.exploration, (st.n_envs,))
            counted = jnp.zeros((), jnp.int32)
        replay = None if self.replay_static is None else rp.replay_init(self.replay_static)
        return carry.replace(
            env_state=env_state,
            obs=self._stack_init(ts.obs),
            frame=ts.obs,
            explore=explore,
            counted=counted,
            layout=layout,
            replay=replay,
        )

    def _model(self, layout) -> tuple[Any, Any]:
        if layout is None:
            return self.model, None
        return self.task.layout_models(self.model, layout)

    def _stack_init(self, obs):
        return obs if self.static.stack == 0 else framestack_init(obs, self.static.stack)

    def _stack_push(self, stack, obs, first):
        return obs if self.static.stack == 0 else framestack_push(stack, obs, first)

    # -- evaluation ---------------------------------------------------------------------------

    def policy(self, learner_state: Any, hyper: TrainHyper) -> EvalPolicy:
        """The greedy policy of ``learner_state`` with this trainer's frame stacking."""
        key = jax.random.PRNGKey(0)  # greedy actions draw nothing

        def act(pstate, obs, first):
            stack = self._stack_push(pstate, obs, first)
            eps = jnp.zeros(jax.tree.leaves(obs)[0].shape[:1], jnp.float32)
            return self.learner.act(key, learner_state, stack, hyper.learner, eps), stack

        return EvalPolicy(init=self._stack_init, act=act)

    @property
    def evaluator(self) -> Any:
        """The evaluation protocol: the one passed in, ``task.evaluator(eval_episodes)``
        (capability ``evaluator``; built on first use: it may precompute on the host; it has no
        traced parameters of its own), or the task itself (capability ``evaluate``)."""
        if self._evaluator is None:
            caps = self.task_contract.capabilities
            self._evaluator = task_evaluator(self.task, caps, self.static.eval_episodes)
        return self._evaluator.obj

    def evaluate(self, learner_state: Any, hyper: TrainHyper, key: Array) -> dict[str, Array]:
        """Greedy test of ``learner_state`` by the task's protocol (jittable, vmappable): the
        one evaluation signature of every trainer (learner state, hyper, key)."""
        policy = self.policy(learner_state, hyper)
        if hyper.eval is None:
            return self.evaluator.evaluate(key, policy, hyper.task, self.model)
        return self.evaluator.evaluate(key, policy, hyper.task, self.model, hyper.eval)

    # -- one iteration ------------------------------------------------------------------------

    def _epsilon(self, carry: TrainCarry) -> Array | None:
        st = self.static
        if st.exploration is None:
            return None
        if self.replay_static is None or not st.random_warmup:
            return carry.explore.epsilon
        warm = carry.replay.count * st.n_envs >= max(st.learning_starts, st.batch_size)
        return jnp.where(warm, carry.explore.epsilon, 1.0)  # uniform random until learning

    def _env_iteration(self, carry: TrainCarry, hyper: TrainHyper):
        st = self.static
        key, k_act, k_env, k_learn, *k_lay = jax.random.split(carry.key, 4 + st.resample_layouts)
        eps = self._epsilon(carry)
        action = self.learner.act(k_act, carry.learner, carry.obs, hyper.learner, eps)
        model, m_axes = self._model(carry.layout)
        env_state, ts = jax.vmap(self.task.step, (0, 0, 0, None, m_axes))(
            jax.random.split(k_env, st.n_envs), carry.env_state, action, hyper.task, model
        )
        done = ts.terminated | ts.truncated
        layout = carry.layout  # renewed where an episode ended: the reset call spawns in it
        if st.resample_layouts:
            layout = self.task.renew_layouts(k_lay[0], st.layouts, layout, done, st.resample_pool)
        moved = ~ts.first | done  # False on next_step reset calls: no transition
        obs = self._stack_push(carry.obs, ts.obs, ts.first)
        explore, counted = carry.explore, carry.counted
        if st.exploration is not None:
            explore, counted = tm.schedule_step(
                st.exploration, hyper.exploration, carry, ts, self._success
            )
        lhyper = hyper.learner
        lr = carry.lr
        if st.adaptive_lr:
            lr = ex.exploration_learning_rate(hyper.exploration, explore).astype(jnp.float32)
            lhyper = lhyper.replace(**{self.learner_contract.names.lr: lr})
        replay = carry.replay
        if self.replay_static is not None:
            replay = rp.replay_add(
                self.replay_static,
                replay,
                carry.frame,
                action,
                ts.reward,
                ts.terminated,
                ts.truncated,
                autoreset=ts.first & ~done,
                final_frame=ts.final_obs if self.replay_static.final_capacity else None,
            )
            active = self._replay_active(carry, replay)
            learner, lm = learn_replay(
                self.learner,
                self.static,
                self.replay_static,
                replay,
                carry.learner,
                lhyper,
                self._gamma(lhyper),  # the learner's declared discount field
                k_learn,
                active,
            )
        else:
            next_obs = self._stack_push(carry.obs, ts.final_obs, jnp.zeros_like(ts.first))
            tr = Transition(carry.obs, action, ts.reward, next_obs, ts.terminated, ts.truncated)
            active = self._budget_left(carry)
            learner, lm = learn_online(
                self.learner, self.static, carry.learner, tr, moved & active, lhyper, k_learn
            )
        n_up = jnp.sum(lm["_applied"])
        succ = tm._metric(ts, self._success) * done
        totals = carry.totals + jnp.stack(
            [jnp.float32(st.n_envs), jnp.sum(done), jnp.sum(succ), n_up]
        )
        new = carry.replace(
            key=key,
            learner=learner,
            iteration=carry.iteration + 1,
            totals=totals,
            lr=lr,
            env_state=env_state,
            obs=obs,
            frame=ts.obs,
            explore=explore,
            counted=counted,
            replay=replay,
            layout=layout,
        )
        eps_mean = None if eps is None else jnp.mean(eps)
        return new, tm.step_metrics(ts, done, moved, eps_mean, lm, self._success)

    def _budget_left(self, carry: TrainCarry) -> Array:
        st = self.static
        if not st.stop_at_budget:
            return jnp.bool_(True)
        return carry.counted < st.exploration.n_episodes

    def _replay_active(self, carry: TrainCarry, replay) -> Array:
        st = self.static
        filled = replay.count * st.n_envs >= max(st.learning_starts, st.batch_size + st.stack)
        # each stream must hold a whole transition (n_step + 1 slots), however many streams
        return filled & self._budget_left(carry) & rp.replay_can_sample(self.replay_static, replay)

    def _dataset_iteration(self, carry: TrainCarry, hyper: TrainHyper):
        key, k_draw = jax.random.split(carry.key)
        lcaps, tcaps = self.learner_contract.capabilities, self.task_contract.capabilities
        allowed = self.learner.action_mask(carry.learner) if "action_mask" in lcaps else None
        relabel = self.task.relabel if "relabel" in tcaps else None
        index = 0 if hyper.data is None else jnp.clip(hyper.data.index, 0, self.n_datasets - 1)
        learner, lm = learn_dataset(
            self.learner,
            self.static,
            self.dataset,
            index,
            allowed,
            relabel,
            carry.learner,
            hyper,
            k_draw,
        )
        reward = lm.pop("_r")
        totals = carry.totals.at[3].add(jnp.sum(lm["_applied"]))
        new = carry.replace(key=key, learner=learner, iteration=carry.iteration + 1, totals=totals)
        return new, tm.dataset_step_metrics(reward, lm)

    # -- the chunk ----------------------------------------------------------------------------

    def run_chunk(self, carry: TrainCarry, hyper: TrainHyper) -> tuple[TrainCarry, dict]:
        """``steps_per_chunk`` iterations in one ``lax.scan`` (+ one evaluation with
        ``eval_in_chunk``); metrics of shape ``[1]``."""
        step = self._dataset_iteration if self.static.data == "dataset" else self._env_iteration

        body = lambda c, _: step(c, hyper)
        n, unroll = self.static.steps_per_chunk, self.static.scan_unroll
        carry, sm = jax.lax.scan(body, carry, None, n, unroll=unroll)
        out = tm.chunk_metrics(self.static, carry, sm)
        if self.static.eval_in_chunk:
            key, k_eval = jax.random.split(carry.key)
            carry = carry.replace(key=key)
            ev = self.evaluate(carry.learner, hyper, k_eval)
            out.update({f"eval/{k}": v for k, v in ev.items() if jnp.ndim(v) == 0})
        return carry, {k: jnp.asarray(v, jnp.float32)[None] for k, v in out.items()}


def make_trainer(task, learner, static: TrainStatic, **kwargs: Any) -> Trainer:
    """Bind ``task`` and ``learner`` into a :class:`Trainer` (see its arguments)."""
    return Trainer(task, learner, static, **kwargs)


__all__ = [
    "DataHyper",
    "PresetInfo",
    "TrainCarry",
    "TrainHyper",
    "TrainStatic",
    "Trainer",
    "make_trainer",
    "stacked_obs_spec",
]
