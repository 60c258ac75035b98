"""DQN learner (Mnih et al.; the report's section 2.2), pure JAX, fitting ``Learner``.

Targets are ``r + gamma * (1 - terminated) * Q_target(s', a*)`` with ``a* = argmax Q_target(s')``
(or ``argmax Q_online(s')`` for double DQN); truncated transitions bootstrap. An n-step batch
(``NStepTransition``, from a replay ring with ``n_step > 1``) carries its per-row ``discount``
(``gamma**m``), which replaces ``gamma``: ``R + discount * (1 - terminated) * Q_target(s_m, a*)``.
The optimiser is ``optax.adam`` wrapped in ``optax.inject_hyperparams``: its learning rate lives in
the optimiser state and ``update`` writes the traced ``hyper.lr`` there before every step, so a
sweep vmaps over ``lr`` and an adaptive learning rate changes every update without recompiling::

    hyper = hyper.replace(lr=adaptive_learning_rate(...))
    state, metrics = learner.update(key, state, batch, hyper)

``act`` accepts any leading batch axes (one robot or ``[n]`` robots in one network call), with a
scalar or per-row epsilon; it is also safe to ``jax.vmap``.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp
import optax
from flax import serialization, struct

from homing_jax.contract import HyperNames
from homing_jax.learners.networks import make_network
from homing_jax.types import Transition

Array = jax.Array
Params = Any

LOSSES = ("mse", "huber")
TARGET_UPDATES = ("hard", "polyak")


@dataclass(frozen=True)
class DQNStatic:
    """Static DQN configuration (changing any field recompiles).

    Attributes:
        obs_shape: one unbatched observation, e.g. ``(85, 84, 4)``.
        num_actions: number of discrete actions.
        network: registered network name ('nature_cnn', 'mlp', ...).
        network_kwargs: module fields as ``(name, value)`` pairs (a dict is accepted and frozen),
            e.g. ``{"hidden_sizes": (32,), "weight_init": "uniform"}``.
        obs_dtype: dtype name of observations (for the init dummy).
        loss: 'mse' (mean squared TD error, PyTorch MSELoss) or 'huber' (optax.huber_loss,
            0.5 td^2 inside ``huber_delta``, PyTorch SmoothL1Loss for delta 1).
        double_dqn: select the bootstrap action with the online network.
        target_update: 'hard' (copy every ``target_period`` updates) or 'polyak' (every update).
        max_grad_norm: global-norm gradient clip before Adam, or None (the report: plain Adam).
        adam_b1, adam_b2, adam_eps: Adam moments (PyTorch defaults).
    """

    obs_shape: tuple[int, ...]
    num_actions: int
    network: str = "nature_cnn"
    network_kwargs: Any = ()
    obs_dtype: str = "uint8"
    loss: str = "huber"
    double_dqn: bool = False
    target_update: str = "hard"
    max_grad_norm: float | None = None
    adam_b1: float = 0.9
    adam_b2: float = 0.999
    adam_eps: float = 1e-8

    def __post_init__(self) -> None:
        kwargs = self.network_kwargs
        items = sorted(kwargs.items()) if isinstance(kwargs, dict) else list(kwargs)
        # Lists become tuples so the config stays hashable (it keys jit caches).
        frozen = tuple((k, tuple(v) if isinstance(v, list) else v) for k, v in items)
        object.__setattr__(self, "network_kwargs", frozen)
        object.__setattr__(self, "obs_shape", tuple(int(d) for d in self.obs_shape))
        if self.loss not in LOSSES:
            raise ValueError(f"unknown loss {self.loss!r}; known: {list(LOSSES)}")
        if self.target_update not in TARGET_UPDATES:
            raise ValueError(
                f"unknown target_update {self.target_update!r}; known: {list(TARGET_UPDATES)}"
            )
        _network(self)  # validate network name and image size now, before any tracing


@struct.dataclass
class DQNHyper:
    """Traced DQN hyper-parameters (vmap a sweep over any leaf).

    Attributes:
        lr: Adam step size (3.125e-5 .. 3.125e-4 in the report's adaptive scheme).
        gamma: discount.
        epsilon: exploration epsilon used by ``act`` when none is passed.
        tau: Polyak rate for ``target_update='polyak'``.
        target_period: updates between hard target copies (an integer).
        huber_delta: Huber loss threshold.
    """

    lr: Any = 3.125e-4
    gamma: Any = 0.99
    epsilon: Any = 0.05
    tau: Any = 0.005
    target_period: Any = 1000
    huber_delta: Any = 1.0


@struct.dataclass
class DQNState:
    """Learner state."""

    params: Params
    target_params: Params
    opt_state: optax.OptState
    step: Array  # int32, updates applied


@functools.cache
def _network(static: DQNStatic) -> nn.Module:
    return make_network(
        static.network, static.obs_shape, static.num_actions, **dict(static.network_kwargs)
    )


def _optimizer(static: DQNStatic) -> optax.GradientTransformation:
    """Adam (after an optional global-norm clip) with an injected, traced learning rate.

    The ``learning_rate`` given here is only the initial value stored in the state:
    ``DQN.update`` overwrites it with ``hyper.lr`` before every step (``_with_lr``).
    """

    def make(learning_rate):
        adam = optax.adam(learning_rate, b1=static.adam_b1, b2=static.adam_b2, eps=static.adam_eps)
        if static.max_grad_norm is None:
            return adam
        return optax.chain(optax.clip_by_global_norm(static.max_grad_norm), adam)

    return optax.inject_hyperparams(make)(learning_rate=DQNHyper().lr)


def _with_lr(opt_state: optax.OptState, lr: Array) -> optax.OptState:
    """``opt_state`` (an ``InjectHyperparamsState``) with its learning rate set to ``lr``."""
    old = opt_state.hyperparams["learning_rate"]
    hyperparams = {**opt_state.hyperparams, "learning_rate": jnp.asarray(lr, old.dtype)}
    return opt_state._replace(hyperparams=hyperparams)


def q_values(static: DQNStatic, params: Params, obs: Array) -> Array:
    """``[..., *obs_shape] -> [..., num_actions]`` Q-values."""
    return _network(static).apply(params, obs)


def compute_targets(
    static: DQNStatic, params: Params, target_params: Params, batch: Transition, gamma: Array
) -> Array:
    """Bootstrapped targets ``[B]``; terminated rows do not bootstrap, truncated rows do.

    ``gamma`` is the bootstrap discount, unless ``batch`` has a per-row ``discount`` field
    (``NStepTransition``), which is used instead.
    """
    q_next_target = q_values(static, target_params, batch.next_obs)
    if static.double_dqn:
        a_star = jnp.argmax(q_values(static, params, batch.next_obs), axis=-1)
    else:
        a_star = jnp.argmax(q_next_target, axis=-1)
    v_next = jnp.take_along_axis(q_next_target, a_star[..., None], axis=-1)[..., 0]
    not_terminal = 1.0 - jnp.asarray(batch.terminated, jnp.float32)
    reward = jnp.asarray(batch.reward, jnp.float32)
    # n-step batches carry gamma**m per row (static: part of the batch's pytree structure)
    discount = getattr(batch, "discount", None)
    discount = gamma if discount is None else jnp.asarray(discount, jnp.float32)
    return jax.lax.stop_gradient(reward + discount * not_terminal * v_next)


def _loss(
    static: DQNStatic, params: Params, batch: Transition, target: Array, hyper: DQNHyper
) -> tuple[Array, tuple[Array, Array]]:
    q = q_values(static, params, batch.obs)
    action = jnp.asarray(batch.action, jnp.int32)
    q_sa = jnp.take_along_axis(q, action[..., None], axis=-1)[..., 0]
    td = q_sa - target
    if static.loss == "mse":
        loss = jnp.mean(td**2)
    else:
        loss = jnp.mean(optax.huber_loss(q_sa, target, delta=hyper.huber_delta))
    return loss, (q, td)


def _update_target(
    static: DQNStatic, state: DQNState, params: Params, step: Array, hyper: DQNHyper
) -> Params:
    """New target params after update number ``step`` (1-based)."""
    if static.target_update == "polyak":
        return optax.incremental_update(params, state.target_params, hyper.tau)
    copy = step % jnp.maximum(jnp.asarray(hyper.target_period, jnp.int32), 1) == 0
    return jax.tree.map(lambda p, t: jnp.where(copy, p, t), params, state.target_params)


def load_params_bytes(template: Params, data: bytes) -> Params:
    """Restore a params pytree saved by ``params_to_bytes`` (msgpack, no pickle).

    Raises:
        ValueError: if the saved tree's structure or leaf shapes differ from ``template``.
    """
    restored = serialization.from_bytes(template, data)
    t_leaves, t_def = jax.tree.flatten(template)
    r_leaves, r_def = jax.tree.flatten(restored)
    if t_def != r_def:
        raise ValueError(f"saved params structure differs: {r_def} vs {t_def}")
    for t, r in zip(t_leaves, r_leaves, strict=True):
        if jnp.shape(t) != jnp.shape(r):
            raise ValueError(f"saved params leaf shape {jnp.shape(r)} != {jnp.shape(t)}")
    return jax.tree.map(jnp.asarray, restored)


def params_to_bytes(params: Params) -> bytes:
    """Serialise a params pytree with flax msgpack (for transfer learning)."""
    return serialization.to_bytes(params)


@dataclass(frozen=True)
class DQN:
    """DQN bound to its static config; hashable, so it can be closed over by ``jax.jit``."""

    static: DQNStatic

    update_mode = "replay"  # learns from minibatches sampled from a replay ring
    # the learner contract (homing_jax/contract.py)
    capabilities = frozenset({"load_params", "q_values", "inert_hyper"})
    hyper_names = HyperNames(lr="lr", gamma="gamma", epsilon="epsilon")

    def inert_hyper(self, hyper: DQNHyper | None = None) -> dict[str, str]:
        """The hyper fields this static config never reads, each with the setting to change."""
        st = self.static
        out = {}
        if st.target_update == "hard":
            out["tau"] = (
                "learner.tau is read only by Polyak target updates and "
                "target_update='hard'; set target_update='polyak' to sweep it"
            )
        else:
            out["target_period"] = (
                "learner.target_period is read only by hard target "
                "copies and target_update='polyak' updates every step; "
                "set target_update='hard' to sweep it"
            )
        if st.loss != "huber":
            out["huber_delta"] = (
                f"learner.huber_delta is read only by the huber loss and "
                f"loss='{st.loss}'; set loss='huber' to sweep it"
            )
        return out

    @property
    def num_actions(self) -> int:
        """Number of discrete actions."""
        return self.static.num_actions

    def default_hyper(self) -> DQNHyper:
        """The report's values (see :class:`DQNHyper`)."""
        return DQNHyper()

    def params(self, state: DQNState) -> Params:
        """The online network's params (what a model file holds)."""
        return state.params

    def load_params(self, state: DQNState, data: bytes) -> DQNState:
        """``state`` restarted from saved params (target equal to them, fresh Adam)."""
        return self.init(jax.random.PRNGKey(0), None, params=load_params_bytes(state.params, data))

    def init(self, key: Array, hyper: DQNHyper, params: Params | None = None) -> DQNState:
        """Initial state: fresh params from ``key``, or ``params`` (e.g. a loaded model).

        The target network starts equal to the online one; Adam moments start at zero.
        ``opt_state`` is optax's ``InjectHyperparamsState`` (``count``, ``hyperparams``,
        ``inner_state``); checkpoints written before it held the bare Adam state.
        """
        del hyper
        if params is None:
            dummy = jnp.zeros(self.static.obs_shape, jnp.dtype(self.static.obs_dtype))
            params = _network(self.static).init(key, dummy)
        return DQNState(
            params=params,
            target_params=params,
            opt_state=_optimizer(self.static).init(params),
            step=jnp.zeros((), jnp.int32),
        )

    def reset_optimizer(self, state: DQNState, reset: Array | bool = True) -> DQNState:
        """Zero the Adam moments and step count where ``reset`` (the report re-creates Adam per
        episode); the injected learning rate is set again by the next ``update``."""
        fresh = _optimizer(self.static).init(state.params)
        opt_state = jax.tree.map(lambda f, o: jnp.where(reset, f, o), fresh, state.opt_state)
        return state.replace(opt_state=opt_state)

    def act(
        self,
        key: Array,
        state: DQNState,
        obs: Array,
        hyper: DQNHyper,
        epsilon: Array | None = None,
    ) -> Array:
        """Epsilon-greedy int32 actions for ``obs`` ``[..., *obs_shape]`` -> ``[...]``.

        Args:
            key: PRNG key (one for the whole batch).
            state: learner state.
            obs: one observation or a batch with any leading axes.
            hyper: hyper-parameters; ``hyper.epsilon`` is used when ``epsilon`` is None.
            epsilon: scalar or per-row epsilon broadcastable to the batch shape (0: greedy).
        """
        q = q_values(self.static, state.params, obs)
        greedy = jnp.argmax(q, axis=-1).astype(jnp.int32)
        eps = hyper.epsilon if epsilon is None else epsilon
        # One bits draw for coin and action (randint costs a second one); the modulo bias is
        # at most num_actions / 2**32.
        bits = jax.random.bits(key, (2, *greedy.shape), jnp.uint32)
        coin = (bits[0] >> 8).astype(jnp.float32) * (2.0**-24)  # uniform in [0, 1)
        random = (bits[1] % jnp.uint32(self.num_actions)).astype(jnp.int32)
        return jnp.where(coin < eps, random, greedy)

    def q_values(self, state: DQNState, obs: Array, hyper: DQNHyper | None = None) -> Array:
        """Q-values ``[..., num_actions]`` of ``obs`` with any leading axes (hyper unused)."""
        del hyper
        return q_values(self.static, state.params, obs)

    def greedy(self, state: DQNState, obs: Array) -> Array:
        """Greedy int32 actions for ``obs`` with any leading axes (no key needed)."""
        return jnp.argmax(q_values(self.static, state.params, obs), axis=-1).astype(jnp.int32)

    def update(
        self, key: Array, state: DQNState, batch: Transition, hyper: DQNHyper
    ) -> tuple[DQNState, dict[str, Array]]:
        """One gradient step on ``batch`` (leading axis B); returns the state and metrics.

        Metrics: ``loss``, ``q_mean`` (mean Q over the batch's actions), ``q_taken_mean``,
        ``target_mean``, ``td_abs_mean``, ``grad_norm`` (before clipping), ``lr``.
        """
        del key  # DQN's update is deterministic
        target = compute_targets(self.static, state.params, state.target_params, batch, hyper.gamma)
        grad_fn = jax.value_and_grad(
            lambda p: _loss(self.static, p, batch, target, hyper), has_aux=True
        )
        (loss, (q, td)), grads = grad_fn(state.params)
        opt_state = _with_lr(state.opt_state, hyper.lr)
        updates, opt_state = _optimizer(self.static).update(grads, opt_state, state.params)
        params = optax.apply_updates(state.params, updates)
        step = state.step + 1
        new_state = DQNState(
            params=params,
            target_params=_update_target(self.static, state, params, step, hyper),
            opt_state=opt_state,
            step=step,
        )
        metrics = {
            "loss": loss,
            "q_mean": jnp.mean(q),
            "q_taken_mean": jnp.mean(td + target),
            "target_mean": jnp.mean(target),
            "td_abs_mean": jnp.mean(jnp.abs(td)),
            "grad_norm": optax.tree.norm(grads),
            "lr": jnp.asarray(hyper.lr, jnp.float32),
        }
        return new_state, metrics


def build_dqn(obs_spec: Any, num_actions: int, **static: Any) -> DQN:
    """The ``"dqn"`` learner for an observation spec and an action count.

    Args:
        obs_spec: the observation the network reads (stacked frames included).
        num_actions: discrete actions of the task.
        **static: other :class:`DQNStatic` fields (``network``, ``network_kwargs``, ``loss``,
            ``double_dqn``, ``target_update``, ``max_grad_norm``, Adam moments); without a
            ``network``, ``nature_cnn`` for an image ``[H, W, C]`` and ``mlp`` otherwise.
    """
    static.setdefault("network", "nature_cnn" if len(obs_spec.shape) == 3 else "mlp")
    return DQN(
        DQNStatic(
            obs_shape=tuple(obs_spec.shape),
            num_actions=int(num_actions),
            obs_dtype=jnp.dtype(obs_spec.dtype).name,
            **static,
        )
    )
