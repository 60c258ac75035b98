"""DQN on the homing task as a chunked, pure, vmappable trainer (the report's experiments).

One *iteration* is one move of all ``n_envs`` robots; everything of it runs inside one jitted
``lax.scan`` chunk::

    eps-greedy act over the n_envs streams -> env.step (physics, sensors, autoreset)
    -> replay_add (uint8 or float frames, per-stream ring) -> frame stacks pushed
    -> exploration schedule step -> updates_per_step x (replay_sample -> DQN update)

*Autoreset.* The homing env resets ``next_step`` (``tasks/core.py``): one sensor render per
move, and the call after an episode's last move is a reset call whose action is ignored. It is
stored as an ``autoreset`` replay slot -- it holds the episode's true last frame, which a
truncated transition bootstraps from, and is never sampled -- and leaves the per-stream
exploration state unchanged; the acting stack restarts on ``ts.first``. A ``same_step`` env
(passed as ``env``) works too, with the side ring of final frames. ``env_steps`` counts env
calls, reset calls included; ``reward/<term>`` are means over the moves that were transitions.

Metrics leave the chunk as arrays of shape ``[1]`` (one evaluation point per chunk, see
``training/loop.py``):

* ``env_steps``, ``updates``, ``episodes``, ``successes``, ``counted_episodes``: cumulative;
* ``episodes_chunk``: episodes that ended in this chunk; ``success_rate``, ``collision_rate``,
  ``timeout_rate``, ``episode_return``, ``episode_length`` are over those (0 when none ended);
* ``loss``, ``q_mean``, ``td_abs_mean``: means over the chunk's applied updates;
* ``epsilon`` (mean over streams and moves), ``lr`` (last learning rate);
* ``reward/<term>``: mean per move.

*Counted episodes.* The report advances its episode counter on successful episodes only
(section 2.1.3). With ``exploration.count_only_successes`` (default) the epsilon schedule and
``counted_episodes`` count successes only; ``training_done`` turns 1 once ``counted_episodes``
reaches ``exploration.n_episodes`` and, with ``stop_at_budget``, learning then stops (the
frozen carry keeps the model of "episode n" while the chunk count stays static).

The epsilon schedule is global: ``linspace(eps_start, eps_end, n_episodes)`` indexed by the
episodes counted over all streams, with the report's per-action decay per stream.

*Procedural layouts.* ``layouts`` (default off) gives every robot its own room: ``init`` samples
``n_envs`` layouts of the training scene from its key (``tasks/layouts.py``: partitions moved,
stretched or removed, spawn points and wall colours redrawn), keeps them in the carry and
steps the envs over the batched model fields (``in_axes``), so one program serves every
layout; each robot keeps its room for the whole run.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
from flax import struct

from homing_jax.learners import exploration as ex
from homing_jax.learners import replay as rp
from homing_jax.learners.dqn import DQN, DQNHyper, DQNState, DQNStatic, load_params_bytes
from homing_jax.tasks import layouts as lay
from homing_jax.tasks.homing import HomingHyper, HomingTask, make_homing

Array = jax.Array


@dataclasses.dataclass(frozen=True)
class DQNHomingStatic:
    """Static config of a DQN homing run (changing any field recompiles).

    Attributes:
        scene: scene name.
        obs: homing observation mode ('state', 'lidar', 'lidar_pose', 'camera_lidar').
        action_set: homing action set.
        reward: reward system name.
        max_steps: moves per episode (60 room8, 100 room10_partitions).
        network: 'mlp' or 'nature_cnn'; network_kwargs as in ``DQNStatic``.
        n_envs: parallel robots (replay streams).
        stack: frames per observation (4 for camera_lidar, 1 for vector obs).
        replay_size: transitions kept in total (split evenly over the streams).
        batch_size: transitions per gradient update.
        updates_per_step: gradient updates per move of all robots.
        learning_starts: transitions stored before updates begin.
        steps_per_chunk: moves per ``run_chunk``; n_chunks: chunks in the run.
        exploration: epsilon strategy, schedule length and the counted-episodes option.
        adaptive_lr: learning rate from collisions/successes (else ``hyper.dqn.lr``).
        stop_at_budget: stop learning once the counted-episode budget is reached.
        loss, double_dqn, target_update, max_grad_norm: as in ``DQNStatic``.
        n_step: steps per replayed transition (1: one-step DQN targets; n > 1: n-step returns
            ``sum_k gamma^k r_{t+k} + gamma^m max Q``, windows cut at episode ends, see
            ``learners/replay.py``).
        eval_episodes: greedy test episodes of :meth:`DQNHomingTrainer.evaluate`.
        layouts: per-env procedural rooms (see module docstring): ``None``/``False`` (off),
            ``True`` (``LayoutStatic()`` ranges), a dict of ``LayoutStatic`` fields (TOML) or
            a ``LayoutStatic``.
    """

    scene: str = "room8"
    obs: str = "state"
    action_set: str = "steer5"
    reward: str = "max_distance"
    max_steps: int = 60
    network: str = "mlp"
    network_kwargs: Any = ()
    n_envs: int = 16
    stack: int = 1
    replay_size: int = 10_000
    batch_size: int = 32
    updates_per_step: int = 1
    learning_starts: int = 500
    steps_per_chunk: int = 100
    n_chunks: int = 10
    exploration: ex.ExplorationStatic = ex.ExplorationStatic()
    adaptive_lr: bool = True
    stop_at_budget: bool = False
    loss: str = "huber"
    double_dqn: bool = True
    target_update: str = "hard"
    max_grad_norm: float | None = 10.0
    n_step: int = 1
    eval_episodes: int = 100
    layouts: Any = None

    def __post_init__(self) -> None:
        lo = self.layouts
        if lo is True:
            lo = lay.LayoutStatic()
        elif isinstance(lo, dict):  # TOML tables give lists: LayoutStatic must stay hashable
            lo = lay.LayoutStatic(
                **{k: tuple(v) if isinstance(v, list) else v for k, v in lo.items()}
            )
        elif not lo:
            lo = None
        if lo is not None and not isinstance(lo, lay.LayoutStatic):
            raise TypeError(f"layouts must be None, bool, dict or LayoutStatic, got {lo!r}")
        object.__setattr__(self, "layouts", lo)
        kw = self.network_kwargs
        items = sorted(kw.items()) if isinstance(kw, dict) else list(kw)
        frozen = tuple((k, tuple(v) if isinstance(v, list) else v) for k, v in items)
        object.__setattr__(self, "network_kwargs", frozen)
        if min(self.n_envs, self.stack, self.batch_size, self.steps_per_chunk) < 1:
            raise ValueError("n_envs, stack, batch_size and steps_per_chunk must be >= 1")
        if self.n_step < 1:
            raise ValueError(f"n_step must be >= 1, got {self.n_step}")
        if self.updates_per_step < 0 or self.n_chunks < 1:
            raise ValueError("need updates_per_step >= 0 and n_chunks >= 1")


@struct.dataclass
class DQNHomingHyper:
    """Traced hyper-parameters: learner, exploration schedule, task."""

    dqn: DQNHyper = DQNHyper()
    exploration: ex.ExplorationHyper = ex.ExplorationHyper()
    task: HomingHyper = HomingHyper()


@struct.dataclass
class DQNHomingCarry:
    """Full training state (donated between chunks)."""

    env_state: Any
    stack: Array  # [n, *frame_shape, k], what the learner acts on
    frame: Array  # [n, *frame_shape], newest frame
    replay: rp.ReplayState
    learner: DQNState
    explore: ex.ExplorationState  # [n] per stream
    counted: Array  # int32, episodes counted by the schedule (all streams)
    totals: Array  # float32 [4]: env_steps, episodes, successes, updates
    lr: Array
    key: Array
    layout: Any = None  # lay.LayoutFields [n_envs, ...] when static.layouts, else None


_TOTALS = ("env_steps", "episodes", "successes", "updates")


class DQNHomingTrainer:
    """The ``Trainer`` of DQN homing (see module docstring).

    Args:
        static: the run's static config.
        init_params: msgpack bytes of a params tree (``params_to_bytes``) to start from, e.g.
            the room8 model for the room10_partitions retrain (transfer learning).
        env: a prebuilt task (defaults to ``make_homing`` from ``static``).
    """

    name = "dqn_homing"
    # the sweep summary (level, speed, stability) is computed on the training success rate
    primary_metric = "success_rate"

    def __init__(
        self,
        static: DQNHomingStatic,
        init_params: bytes | None = None,
        env: HomingTask | None = None,
    ):
        self.static = static
        self.n_chunks = static.n_chunks
        self.iterations_per_chunk = static.steps_per_chunk
        self.env = env or make_homing(
            static.scene,
            obs=static.obs,
            action_set=static.action_set,
            reward=static.reward,
            max_steps=static.max_steps,
        )
        self.model = self.env.scene.mjx_model
        if static.layouts is not None:  # matids cleared once so geom_rgba colours are seen
            self.model = lay.layout_model(self.env.scene, static.layouts)
        spec = self.env.obs_spec
        self.frame_shape = tuple(spec.shape)
        self.frame_dtype = jnp.dtype(spec.dtype).name
        self.dqn = DQN(
            DQNStatic(
                obs_shape=(*self.frame_shape, static.stack),
                num_actions=self.env.num_actions,
                network=static.network,
                network_kwargs=static.network_kwargs,
                obs_dtype=self.frame_dtype,
                loss=static.loss,
                double_dqn=static.double_dqn,
                target_update=static.target_update,
                max_grad_norm=static.max_grad_norm,
            )
        )
        cap = max(static.replay_size // static.n_envs, static.stack + static.n_step + 1)
        # next_step: a truncated move's last frame is the next (autoreset) slot's frame
        same_step = self.env.static.autoreset == "same_step"
        self.replay_static = rp.ReplayStatic(
            capacity=cap,
            n_streams=static.n_envs,
            frame_shape=self.frame_shape,
            frame_dtype=self.frame_dtype,
            stack=static.stack,
            batch_size=static.batch_size,
            final_capacity=cap // self.env.static.max_steps + 1 if same_step else 0,
            n_step=static.n_step,
        )
        self._init_params = init_params
        self._evaluator = None

    def default_hyper(self) -> DQNHomingHyper:
        """The report's final-approach values (Table 1 schedule endpoints are presets)."""
        return DQNHomingHyper(task=self.env.default_hyper())

    def evaluate(self, learner: DQNState, hyper: DQNHomingHyper, key: Array) -> dict[str, Array]:
        """``static.eval_episodes`` greedy test episodes in the training scene (jittable).

        Returns success_rate, collision_rate, timeout_rate, mean_steps, mean_steps_success,
        mean_shortest_m, spl, episodes (see ``training/evaluate.py``).
        """
        if self._evaluator is None:  # host-side grid and distance fields, built once
            from homing_jax.training.evaluate import make_evaluator

            self._evaluator = make_evaluator(
                self.env, self.dqn, self.static.stack, self.static.eval_episodes
            )
        return self._evaluator(learner, hyper.task, key)

    def learner_state(self, carry: DQNHomingCarry) -> DQNState:
        """The DQN state (params, target, Adam) of ``carry``."""
        return carry.learner

    def init_learner(self, key: Array, hyper: DQNHomingHyper) -> DQNState:
        """Fresh DQN state, or one whose params are the ``init_params`` bytes (transfer)."""
        learner = self.dqn.init(key, hyper.dqn)
        if self._init_params is not None:
            params = load_params_bytes(learner.params, self._init_params)
            learner = self.dqn.init(key, hyper.dqn, params=params)
        return learner

    def init(self, key: Array, hyper: DQNHomingHyper) -> DQNHomingCarry:
        """Reset all robots, an empty replay, fresh (or loaded) params."""
        k_env, k_net, k_run = jax.random.split(key, 3)
        n = self.static.n_envs
        layout = None
        if self.static.layouts is not None:  # a separate stream: the other keys stay as before
            k_lay = jax.random.fold_in(key, 0x1A7)
            layout = lay.sample_layouts(k_lay, self.env.scene, self.static.layouts, n)
        model, m_axes = self._env_model(layout)
        env_state, ts = jax.vmap(self.env.reset, (0, None, m_axes))(
            jax.random.split(k_env, n), hyper.task, model
        )
        learner = self.init_learner(k_net, hyper)
        frame = ts.obs
        return DQNHomingCarry(
            env_state=env_state,
            stack=rp.framestack_init(frame, self.static.stack),
            frame=frame,
            replay=rp.replay_init(self.replay_static),
            learner=learner,
            explore=ex.exploration_init(self.static.exploration, hyper.exploration, (n,)),
            counted=jnp.zeros((), jnp.int32),
            totals=jnp.zeros((len(_TOTALS),), jnp.float32),
            lr=jnp.asarray(hyper.dqn.lr, jnp.float32),
            key=k_run,
            layout=layout,
        )

    def _env_model(self, layout: lay.LayoutFields | None) -> tuple[Any, Any]:
        """``(model, in_axes)`` the envs step with: shared, or one layout per env."""
        if layout is None:
            return self.model, None
        model = lay.apply_layout(self.model, layout)
        return model, lay.model_axes(model)

    # -- one iteration ------------------------------------------------------------------------

    def _act_and_step(self, carry: DQNHomingCarry, hyper: DQNHomingHyper, key: Array):
        """Epsilon-greedy actions for all streams, then one batched env step."""
        st = self.static
        k_act, k_env = jax.random.split(key)
        warm = carry.replay.count * st.n_envs >= max(st.learning_starts, st.batch_size)
        eps = jnp.where(warm, carry.explore.epsilon, 1.0)  # uniform random until learning
        action = self.dqn.act(k_act, carry.learner, carry.stack, hyper.dqn, True, epsilon=eps)
        model, m_axes = self._env_model(carry.layout)
        env_state, ts = jax.vmap(self.env.step, (0, 0, 0, None, m_axes))(
            jax.random.split(k_env, st.n_envs), carry.env_state, action, hyper.task, model
        )
        return action, eps, env_state, ts

    def _schedule(self, carry: DQNHomingCarry, hyper: DQNHomingHyper, ts) -> tuple:
        """Advance the global episodic epsilon schedule and the per-stream action decay (not on
        reset calls: no action was taken)."""
        st = self.static.exploration
        success = ts.metrics["success"] > 0
        collided = ts.metrics["collision"] > 0
        done = ts.terminated | ts.truncated
        counted_now = done & success if st.count_only_successes else done
        # index every stream's linspace by the global count, so n_episodes means all robots
        explore = carry.explore.replace(episode=jnp.broadcast_to(carry.counted, (ts.reward.shape)))
        explore = ex.exploration_step(
            st,
            hyper.exploration,
            explore,
            ts.reward,
            ts.terminated,
            ts.truncated,
            collided,
            success,
        )
        counted = carry.counted + jnp.sum(counted_now).astype(jnp.int32)
        eps_global = ex.linear_episode_epsilon(
            hyper.exploration.eps_start, hyper.exploration.eps_end, counted, st.n_episodes
        )
        # streams that just ended an episode start the new one at the global schedule value
        eps = jnp.where(done, eps_global, explore.epsilon)
        explore = explore.replace(epsilon=eps.astype(jnp.float32))
        moved = ~ts.first | done  # False on next_step reset calls
        kept = carry.explore.replace(episode=explore.episode)
        return jax.tree.map(lambda a, b: jnp.where(moved, a, b), explore, kept), counted

    def _learn(self, learner: DQNState, replay: rp.ReplayState, hyper: DQNHyper, key, active):
        """``updates_per_step`` gradient updates, applied only where ``active``."""

        def one(ls, k):
            batch = rp.replay_sample(self.replay_static, replay, k, hyper.gamma)
            new, m = self.dqn.update(k, ls, batch, hyper)
            new = jax.tree.map(lambda a, b: jnp.where(active, a, b), new, ls)
            return new, {k2: m[k2] for k2 in ("loss", "q_mean", "td_abs_mean")}

        n = self.static.updates_per_step
        if n == 0:
            zero = jnp.zeros((0,), jnp.float32)
            return learner, {"loss": zero, "q_mean": zero, "td_abs_mean": zero}
        return jax.lax.scan(one, learner, jax.random.split(key, n))

    def _iteration(self, carry: DQNHomingCarry, hyper: DQNHomingHyper):
        st = self.static
        key, k_step, k_learn = jax.random.split(carry.key, 3)
        action, eps, env_state, ts = self._act_and_step(carry, hyper, k_step)
        done = ts.terminated | ts.truncated
        replay = rp.replay_add(
            self.replay_static,
            carry.replay,
            carry.frame,
            action,
            ts.reward,
            ts.terminated,
            ts.truncated,
            autoreset=ts.first & ~done,
            final_frame=ts.final_obs if self.replay_static.final_capacity else None,
        )
        stack = rp.framestack_push(carry.stack, ts.obs, ts.first)
        explore, counted = self._schedule(carry, hyper, ts)
        lr = ex.exploration_learning_rate(hyper.exploration, explore) if st.adaptive_lr else None
        lr = jnp.asarray(hyper.dqn.lr if lr is None else lr, jnp.float32)
        budget_left = carry.counted < st.exploration.n_episodes
        active = (replay.count * st.n_envs >= max(st.learning_starts, st.batch_size + st.stack)) & (
            budget_left | (not st.stop_at_budget)
        )
        # each stream must hold a whole transition (n_step + 1 slots), however many streams
        active = active & rp.replay_can_sample(self.replay_static, replay)
        learner, lm = self._learn(carry.learner, replay, hyper.dqn.replace(lr=lr), k_learn, active)
        n_up = active.astype(jnp.float32) * st.updates_per_step
        success = ts.metrics["success"] * done
        totals = carry.totals + jnp.stack(
            [jnp.float32(st.n_envs), jnp.sum(done), jnp.sum(success), n_up]
        )
        new = DQNHomingCarry(
            env_state, stack, ts.obs, replay, learner, explore, counted, totals, lr, key,
            layout=carry.layout,
        )  # fmt: skip
        return new, self._step_metrics(ts, done, eps, lm, active)

    @staticmethod
    def _step_metrics(ts, done, eps, lm, active) -> dict[str, Array]:
        m = ts.metrics
        moves = jnp.maximum(jnp.sum(~ts.first | done), 1)  # transitions, not reset calls
        out = {
            "done": jnp.sum(done),
            "success": jnp.sum(m["success"] * done),
            "collision": jnp.sum(m["collision"] * ts.terminated),
            "timeout": jnp.sum(ts.truncated),
            "return": jnp.sum(m["episode_return"]),
            "length": jnp.sum(m["episode_length"]),
            "epsilon": jnp.mean(eps),
            "active": active.astype(jnp.float32),
        }
        for k in ("loss", "q_mean", "td_abs_mean"):
            out[k] = jnp.mean(lm[k]) if lm[k].size else jnp.float32(0.0)
        out.update({k: jnp.sum(v) / moves for k, v in m.items() if k.startswith("reward/")})
        return out

    # -- the chunk ----------------------------------------------------------------------------

    def run_chunk(
        self, carry: DQNHomingCarry, hyper: DQNHomingHyper
    ) -> tuple[DQNHomingCarry, dict[str, Array]]:
        """``steps_per_chunk`` iterations in one ``lax.scan``; metrics of shape ``[1]``."""

        def body(c, _):
            return self._iteration(c, hyper)

        carry, sm = jax.lax.scan(body, carry, None, length=self.static.steps_per_chunk)
        return carry, self._chunk_metrics(carry, sm)

    def _chunk_metrics(self, carry: DQNHomingCarry, sm: dict[str, Array]) -> dict[str, Array]:
        eps_done = jnp.sum(sm["done"])
        per_ep = jnp.maximum(eps_done, 1.0)
        n_active = jnp.maximum(jnp.sum(sm["active"]), 1.0)
        out = {k: carry.totals[i] for i, k in enumerate(_TOTALS)}
        out.update(
            {
                "counted_episodes": carry.counted.astype(jnp.float32),
                "training_done": (carry.counted >= self.static.exploration.n_episodes).astype(
                    jnp.float32
                ),
                "episodes_chunk": eps_done,
                "success_rate": jnp.sum(sm["success"]) / per_ep,
                "collision_rate": jnp.sum(sm["collision"]) / per_ep,
                "timeout_rate": jnp.sum(sm["timeout"]) / per_ep,
                "episode_return": jnp.sum(sm["return"]) / per_ep,
                "episode_length": jnp.sum(sm["length"]) / per_ep,
                "epsilon": jnp.mean(sm["epsilon"]),
                "lr": carry.lr,
            }
        )
        for k in ("loss", "q_mean", "td_abs_mean"):
            out[k] = jnp.sum(sm[k] * sm["active"]) / n_active
        out.update({k: jnp.mean(v) for k, v in sm.items() if k.startswith("reward/")})
        return {k: jnp.asarray(v, jnp.float32)[None] for k, v in out.items()}
