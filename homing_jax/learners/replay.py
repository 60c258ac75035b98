"""Device-resident replay ring for N parallel env streams, storing single frames.

Each call to ``replay_add`` writes one *slot* per stream at the shared write pointer. Slot ``t``
holds the newest frame ``f_t`` of the observation the action was taken on, the action, the
reward, ``terminated`` and ``truncated``, a ``start`` flag (``f_t`` is the first frame of an
episode) and an ``autoreset`` flag (the env step of slot ``t`` was a ``next_step`` reset call,
no transition). k-frame stacks are rebuilt at sample time, Atari style: a stack never reaches
back past its episode's first frame, which is repeated instead. The next observation of slot
``t`` is the stack of ``t`` shifted by one frame plus ``f_{t+1}`` (the frame of slot ``t+1``).

Contract for the training loop (``tasks/core.py`` describes the two autoreset modes;
``newest(o)`` is the single frame of an observation, ``[n, *frame_shape]`` over the streams)::

    rb = replay_init(static)
    frame = newest(ts.obs)
    stack = framestack_init(frame, k)                     # what the learner acts on
    loop:
        a = learner.act(key, ls, stack, hyper, epsilon)
        env_state, ts = env.step(key, env_state, a, ...)
        rb = replay_add(static, rb, frame, a, ts.reward, ts.terminated, ts.truncated,
                        autoreset=ts.first & ~ts.done,     # next_step: reset calls
                        final_frame=newest(ts.final_obs))  # only when final_capacity > 0
        frame = newest(ts.obs)
        stack = framestack_push(stack, frame, ts.first)

``framestack_push`` (:mod:`homing_jax.learners.framestack`) pads exactly as sampling does, so
the replayed ``obs`` of a step equals the stack the learner acted on. ``start`` flags are
derived: a slot starts an episode when the previous slot of its stream was an autoreset, or
was done and this slot is no autoreset (the very first slot always does); pass ``is_start``
only to force extra starts (e.g. after resetting envs by hand).

``next_step`` autoreset (the homing default). The call that ends an episode returns the frame it
reached, so the next slot -- the reset call's, flagged ``autoreset`` -- holds the episode's
true last frame: a truncated transition bootstraps from it with no side ring
(``final_capacity = 0``). Autoreset slots are never sampled (their action was ignored) and the
slot after one starts the next episode, so no stack spans two episodes.

``same_step`` autoreset. The frame after a truncated step is the reset frame, not the episode's
true last frame, so a truncated transition can bootstrap only if that last frame is kept. With
``final_capacity > 0`` the loop passes ``final_frame`` and truncated steps store it in a small
per-stream side ring; ``final_capacity >= capacity // max_episode_steps + 1`` never loses one
when only the time limit truncates (truncations of a stream are then ``max_episode_steps``
apart). Otherwise, or once that side ring has overwritten it, a truncated transition is *not
sampled* rather than given a wrong target. Terminated transitions need no next frame.

Sampling is uniform over valid (slot, stream) pairs: the newest slot (its next frame is not
written yet) and, once the ring has wrapped, the oldest ``k - 1`` slots (their stacks may reach
overwritten frames) are excluded by the index range; autoreset slots and unavailable truncated
transitions are rejected and redrawn up to ``sample_tries`` times (with rejected fraction p the
leftover chance of keeping one is p**sample_tries, e.g. 0.2**8 = 3e-6).

n-step returns (``n_step = n > 1``, opt-in). A transition at slot ``t`` covers a window of
``m <= n`` steps ``t .. t+m-1``: it ends at the first step that ended the episode
(terminated or truncated) or whose next slot is an autoreset or episode start (so no window
crosses a reset call or an episode boundary), else after ``n`` steps. ``replay_sample(...,
gamma=)`` then returns an ``NStepTransition``: ``reward = sum_k gamma**k r_{t+k}`` over the
window, ``discount = gamma**m``, ``terminated``/``truncated`` of the window's last step, and
``next_obs`` built from the last step exactly as a 1-step transition of that step (a truncated
last step bootstraps from the episode's true last frame: the autoreset slot's or the side
ring's; an unavailable one is rejected). The newest ``n`` slots are not sampled (their windows
may need slots not written yet); windows only reach newer slots, which are never overwritten.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
from flax import struct

from homing_jax.types import NStepTransition, Transition

Array = jax.Array


@dataclass(frozen=True)
class ReplayStatic:
    """Shapes of the replay ring (static: changing any of them recompiles).

    Attributes:
        capacity: time steps (slots) kept *per stream*; the ring holds ``capacity * n_streams``
            transitions in total.
        n_streams: number of parallel env streams written by each ``replay_add``.
        frame_shape: shape of one frame, e.g. ``(85, 84)``; stacks are ``[*frame_shape, k]``.
        frame_dtype: dtype name of stored frames.
        stack: frames per observation (k).
        batch_size: transitions per ``replay_sample``.
        final_capacity: true last frames of truncated episodes kept per stream, for
            ``same_step`` autoreset (0: none kept; a truncated transition is then sampled only
            when the next slot is a ``next_step`` autoreset holding its last frame).
        sample_tries: draws per batch element when rejecting unavailable truncated transitions.
        n_step: steps per transition (1: one-step transitions; > 1: n-step returns, see the
            module docstring).
    """

    capacity: int
    n_streams: int
    frame_shape: tuple[int, ...]
    frame_dtype: str = "uint8"
    stack: int = 4
    batch_size: int = 32
    final_capacity: int = 0
    sample_tries: int = 8
    n_step: int = 1

    def __post_init__(self) -> None:
        object.__setattr__(self, "frame_shape", tuple(int(d) for d in self.frame_shape))
        if self.stack < 1:
            raise ValueError(f"stack must be >= 1, got {self.stack}")
        if self.n_streams < 1 or self.batch_size < 1 or self.sample_tries < 1:
            raise ValueError(
                "n_streams, batch_size and sample_tries must be >= 1, got "
                f"{self.n_streams}, {self.batch_size}, {self.sample_tries}"
            )
        if self.n_step < 1:
            raise ValueError(f"n_step must be >= 1, got {self.n_step}")
        nx = self.n_step - 1  # extra steps a window needs beyond one transition
        if self.capacity < self.stack + 1 + nx:
            need = f"stack + {'n_step' if nx else '1'} ({self.stack + 1 + nx})"
            raise ValueError(
                f"capacity ({self.capacity} steps per stream) must be >= {need} "
                "so a full stack and its next frame fit"
            )
        stored = (self.capacity - self.stack - nx) * self.n_streams
        if self.batch_size > stored:
            minus = f" - (n_step - 1) {nx}" if nx else ""
            raise ValueError(
                f"batch_size {self.batch_size} exceeds the transitions a full ring can serve: "
                f"(capacity {self.capacity} - stack {self.stack}{minus}) * n_streams "
                f"{self.n_streams} = {stored}"
            )
        if self.final_capacity < 0:
            raise ValueError(f"final_capacity must be >= 0, got {self.final_capacity}")
        jnp.dtype(self.frame_dtype)  # fails early on a bad dtype name


@struct.dataclass
class ReplayState:
    """Ring contents; slot axis first, stream axis second."""

    frames: Array  # [cap, n, *frame_shape]
    action: Array  # [cap, n] int32
    reward: Array  # [cap, n] float32
    terminated: Array  # [cap, n] bool
    truncated: Array  # [cap, n] bool
    start: Array  # [cap, n] bool, frame is an episode's first
    autoreset: Array  # [cap, n] bool, slot of a next_step reset call (never sampled)
    final_frames: Array  # [final_cap, n, *frame_shape]
    final_ref: Array  # [cap, n] int32, index of the slot's final frame write (per stream)
    final_count: Array  # [n] int32, final frames written per stream
    ptr: Array  # int32, next slot to write
    count: Array  # int32, slots written so far, saturating at capacity


def replay_init(static: ReplayStatic) -> ReplayState:
    """Return an empty ring (all zeros)."""
    cap, n, fcap = static.capacity, static.n_streams, static.final_capacity
    dtype = jnp.dtype(static.frame_dtype)
    return ReplayState(
        frames=jnp.zeros((cap, n, *static.frame_shape), dtype),
        action=jnp.zeros((cap, n), jnp.int32),
        reward=jnp.zeros((cap, n), jnp.float32),
        terminated=jnp.zeros((cap, n), bool),
        truncated=jnp.zeros((cap, n), bool),
        start=jnp.zeros((cap, n), bool),
        autoreset=jnp.zeros((cap, n), bool),
        final_frames=jnp.zeros((fcap, n, *static.frame_shape), dtype),
        final_ref=jnp.zeros((cap, n), jnp.int32),
        final_count=jnp.zeros((n,), jnp.int32),
        ptr=jnp.zeros((), jnp.int32),
        count=jnp.zeros((), jnp.int32),
    )


def replay_add(
    static: ReplayStatic,
    state: ReplayState,
    frame: Array,
    action: Array,
    reward: Array,
    terminated: Array,
    truncated: Array,
    *,
    is_start: Array | None = None,
    autoreset: Array | None = None,
    final_frame: Array | None = None,
) -> ReplayState:
    """Write one step of every stream (see the module docstring for the loop contract).

    Args:
        static: ring shapes.
        state: current ring.
        frame: ``[n, *frame_shape]`` newest frame of the observation that was acted on.
        action: ``[n]`` actions taken.
        reward: ``[n]`` rewards received.
        terminated: ``[n]`` episode ended in a terminal state (no bootstrap).
        truncated: ``[n]`` episode was cut (time limit); bootstraps from the true last frame.
        is_start: optional ``[n]`` extra episode-start marks for ``frame`` (e.g. after a manual
            reset); starts after done steps and autoresets are derived automatically.
        autoreset: optional ``[n]``, the step was a ``next_step`` reset call (``ts.first &
            ~ts.done``): ``frame`` is the previous episode's last frame, the slot is never
            sampled and the next one starts an episode. ``None``: no autoresets.
        final_frame: ``[n, *frame_shape]`` pre-reset next frame; required iff
            ``static.final_capacity > 0`` (only its truncated rows are stored).

    Returns:
        The new ring; pure ``.at[].set`` updates, so the caller may donate ``state``.
    """
    n, cap = static.n_streams, static.capacity
    if frame.shape != (n, *static.frame_shape):
        raise ValueError(f"frame shape {frame.shape} != {(n, *static.frame_shape)}")
    if (final_frame is None) != (static.final_capacity == 0):
        raise ValueError("pass final_frame exactly when static.final_capacity > 0")
    ptr = state.ptr
    prev = (ptr - 1) % cap
    autoreset = jnp.zeros((n,), bool) if autoreset is None else jnp.asarray(autoreset, bool)
    # A frame starts an episode when its stream's previous step ended one (same_step) or was a
    # reset call (next_step; the slot right after a done one is that call's, holding the old
    # episode's last frame); the first slot always does.
    prev_done = state.terminated[prev] | state.truncated[prev]
    start = (prev_done & ~autoreset) | state.autoreset[prev] | (state.count == 0)
    if is_start is not None:
        start = start | is_start
    truncated = jnp.asarray(truncated, bool)
    new = state.replace(
        frames=state.frames.at[ptr].set(frame.astype(state.frames.dtype)),
        action=state.action.at[ptr].set(jnp.asarray(action, jnp.int32)),
        reward=state.reward.at[ptr].set(jnp.asarray(reward, jnp.float32)),
        terminated=state.terminated.at[ptr].set(jnp.asarray(terminated, bool)),
        truncated=state.truncated.at[ptr].set(truncated),
        start=state.start.at[ptr].set(start),
        autoreset=state.autoreset.at[ptr].set(autoreset),
        final_ref=state.final_ref.at[ptr].set(state.final_count),
        ptr=(ptr + 1) % cap,
        count=jnp.minimum(state.count + 1, cap),
    )
    if final_frame is not None:
        streams = jnp.arange(n)
        pos = state.final_count % static.final_capacity
        old = state.final_frames[pos, streams]
        keep = truncated.reshape((n,) + (1,) * len(static.frame_shape))
        written = jnp.where(keep, final_frame.astype(old.dtype), old)
        new = new.replace(
            final_frames=state.final_frames.at[pos, streams].set(written),
            final_count=state.final_count + truncated.astype(jnp.int32),
        )
    return new


def replay_can_sample(static: ReplayStatic, state: ReplayState, min_steps: int = 2) -> Array:
    """True once at least ``max(min_steps, n_step + 1)`` steps are stored (sampling needs
    ``n_step + 1``: two for one-step transitions)."""
    return state.count >= max(min_steps, static.n_step + 1)


def _slot_of_age(static: ReplayStatic, state: ReplayState, age: Array) -> Array:
    """Slot index of the entry written ``age`` adds ago (age 0 = newest)."""
    return (state.ptr - 1 - age) % static.capacity


def _next_is_last_frame(static: ReplayStatic, state: ReplayState, age: Array, stream: Array):
    """Whether the slot after ``age`` is a reset call's, holding the episode's last frame."""
    return state.autoreset[_slot_of_age(static, state, age - 1), stream]


def _final_available(static: ReplayStatic, state: ReplayState, slot: Array, stream: Array):
    """Whether a (slot, stream) truncated transition still has its side-ring last frame."""
    if static.final_capacity == 0:
        return jnp.zeros(slot.shape, bool)
    age = state.final_count[stream] - state.final_ref[slot, stream]
    return age <= static.final_capacity


def _uniform_below(bits: Array, n: Array) -> Array:
    """Map uint32 random bits to integers in [0, n); modulo bias <= n / 2**32 (negligible).

    One ``bits`` draw replaces ``randint``'s two, which matters for compile time on CPU.
    """
    return (bits % jnp.asarray(n, jnp.uint32)).astype(jnp.int32)


def _window_steps(static: ReplayStatic, state: ReplayState, age: Array, stream: Array):
    """Steps ``m`` (1..n_step) of the n-step windows starting at ``age`` (see module docstring).

    A window ends after a step that ended the episode or whose next slot is an autoreset or an
    episode start; every slot read here is at age >= ``age - n_step`` >= 0 (written, kept).
    """
    n = static.n_step
    ages = age[..., None] - jnp.arange(n - 1)  # steps 0 .. n-2 (the last one always ends it)
    s = stream[..., None]
    slots = _slot_of_age(static, state, ages)
    after = _slot_of_age(static, state, ages - 1)
    stop = (
        state.terminated[slots, s]
        | state.truncated[slots, s]
        | state.autoreset[after, s]
        | state.start[after, s]
    )
    return jnp.where(stop.any(-1), jnp.argmax(stop, -1) + 1, n).astype(age.dtype)


def _draw(static: ReplayStatic, state: ReplayState, key: Array) -> tuple[Array, Array, Array]:
    """Uniform (age, stream) draws over valid transitions, by bounded rejection.

    Returns ``age``, ``stream`` and ``last``, the age of the window's last step (``age`` for
    ``n_step == 1``).
    """
    n = static.n_step
    bits = jax.random.bits(key, (2, static.sample_tries, static.batch_size), jnp.uint32)
    full = state.count >= static.capacity
    # Age >= n: the window's next frames exist. Once wrapped, the oldest k-1 slots may need
    # lost frames.
    max_age = jnp.where(full, static.capacity - static.stack, state.count - 1)
    age = n + _uniform_below(bits[0], jnp.maximum(max_age - (n - 1), 1))
    stream = _uniform_below(bits[1], static.n_streams)
    last = age if n == 1 else age - (_window_steps(static, state, age, stream) - 1)
    slot = _slot_of_age(static, state, age)
    last_slot = slot if n == 1 else _slot_of_age(static, state, last)
    has_next = (
        ~state.truncated[last_slot, stream]
        | _next_is_last_frame(static, state, last, stream)
        | _final_available(static, state, last_slot, stream)
    )
    ok = has_next & ~state.autoreset[slot, stream]
    pick = jnp.where(ok.any(0), jnp.argmax(ok, 0), static.sample_tries - 1)
    cols = jnp.arange(static.batch_size)
    return age[pick, cols], stream[pick, cols], last[pick, cols]


def _gather_stack(static: ReplayStatic, state: ReplayState, age: Array, stream: Array):
    """``[B, *frame_shape, k]`` stacks ending at ``age``, padded by each episode's first frame."""
    k = static.stack
    back = jnp.arange(k)  # 0 = newest frame of the stack
    if k > 1:
        # First episode start at or before the newest frame, searching backwards k-1 slots.
        starts = state.start[
            _slot_of_age(static, state, age[:, None] + back[None, :-1]), stream[:, None]
        ]
        first = jnp.where(starts.any(1), jnp.argmax(starts, 1), k - 1)
        back = jnp.minimum(back[None, :], first[:, None])  # [B, k]
    else:
        back = jnp.zeros((age.shape[0], 1), jnp.int32)
    slots = _slot_of_age(static, state, age[:, None] + back)
    frames = state.frames[slots, stream[:, None]]  # [B, k, *frame_shape]
    return jnp.moveaxis(frames[:, ::-1], 1, -1)  # oldest first along the last axis


def replay_sample(
    static: ReplayStatic, state: ReplayState, key: Array, gamma: Array | float | None = None
) -> Transition:
    """Sample ``batch_size`` transitions with rebuilt stacks.

    Args:
        static: ring shapes.
        state: the ring.
        key: PRNG key.
        gamma: discount (may be traced); required iff ``static.n_step > 1``.

    Returns:
        ``Transition`` with ``obs`` and ``next_obs`` ``[B, *frame_shape, k]`` (frame dtype),
        ``action`` int32 ``[B]``, ``reward`` float32 ``[B]``, ``terminated``/``truncated``
        bool ``[B]``; with ``n_step > 1`` an ``NStepTransition`` whose ``reward`` is the
        window's discounted return and ``discount`` float32 ``[B]`` is ``gamma**m``.
        Meaningful only when ``replay_can_sample`` holds.
    """
    n = static.n_step
    if n > 1 and gamma is None:
        raise ValueError("replay_sample needs gamma when static.n_step > 1")
    age, stream, last = _draw(static, state, key)
    slot = _slot_of_age(static, state, age)
    last_slot = slot if n == 1 else _slot_of_age(static, state, last)
    obs = _gather_stack(static, state, age, stream)
    truncated = state.truncated[last_slot, stream]
    next_frame = state.frames[_slot_of_age(static, state, last - 1), stream]
    if static.final_capacity > 0:  # same_step: the next slot holds the reset frame
        fpos = state.final_ref[last_slot, stream] % static.final_capacity
        use = truncated & ~_next_is_last_frame(static, state, last, stream)
        use = use.reshape(truncated.shape + (1,) * len(static.frame_shape))
        next_frame = jnp.where(use, state.final_frames[fpos, stream], next_frame)
    base = obs if n == 1 else _gather_stack(static, state, last, stream)
    next_obs = jnp.concatenate([base[..., 1:], next_frame[..., None]], axis=-1)
    out = dict(
        obs=obs,
        action=state.action[slot, stream],
        reward=state.reward[slot, stream],
        next_obs=next_obs,
        terminated=state.terminated[last_slot, stream],
        truncated=truncated,
    )
    if n == 1:
        return Transition(**out)
    m = age - last + 1  # [B] steps in each window
    steps = jnp.arange(n)
    rewards = state.reward[_slot_of_age(static, state, age[:, None] - steps), stream[:, None]]
    g = jnp.asarray(gamma, jnp.float32)
    powers = jnp.concatenate([jnp.ones((1,), jnp.float32), jnp.cumprod(jnp.full((n,), g))])
    weights = jnp.where(steps[None, :] < m[:, None], powers[None, :n], 0.0)
    out["reward"] = jnp.sum(weights * rewards, axis=-1)
    return NStepTransition(**out, discount=powers[m])
