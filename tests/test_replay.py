"""Replay ring: wrap-around, episode-boundary stacking, truncation handling, loop contract.

Frames encode (time, stream) in their pixels, so every sampled stack can be checked exactly
against a reference built in numpy from the same episode schedule.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from homing_jax.learners.framestack import framestack_init, framestack_push
from homing_jax.learners.replay import (
    ReplayStatic,
    replay_add,
    replay_can_sample,
    replay_init,
    replay_sample,
)

T, N, K = 15, 2, 3
FINAL_OFFSET = 100  # final (pre-reset) frames carry time + 100 so they are recognisable


def _schedule():
    """Hand-made episodes; with capacity 6 and k=3 the sampleable times are 11..13.

    Stream 0: terminated at 8 (episode 9..12), truncated at 12 (start at 13).
    Stream 1: truncated at 10, 11, 13, 14 and terminated at 12, so t=11's final frame is lost
    once a side ring of 2 has taken the truncations at 13 and 14.
    """
    term = np.zeros((T, N), bool)
    trunc = np.zeros((T, N), bool)
    term[[1, 8], 0] = True
    trunc[[3, 12], 0] = True
    term[[5, 12], 1] = True
    trunc[[10, 11, 13, 14], 1] = True
    action = (np.arange(T)[:, None] * 3 + np.arange(N)[None, :]) % 5
    reward = np.arange(T)[:, None] + 0.1 * np.arange(N)[None, :]
    return term, trunc, action.astype(np.int32), reward.astype(np.float32)


def _frame(t, j, final=False):
    return np.array([t + (FINAL_OFFSET if final else 0), j], np.uint8)


def _ref_stack(t, j, term, trunc):
    start = t
    while start > 0 and not (term[start - 1, j] or trunc[start - 1, j]):
        start -= 1
    return np.stack([_frame(max(t - (K - 1 - i), start), j) for i in range(K)], axis=-1)


def _available(t, j, trunc, final_capacity):
    """A truncated step keeps its final frame until ``final_capacity`` later truncations."""
    later = trunc[t:, j].sum()  # this truncation and those after it
    return final_capacity > 0 and later <= final_capacity


def _fill(static: ReplayStatic, term, trunc, action, reward):
    """Run the documented loop contract inside a jitted lax.scan; also return acting stacks."""
    frames0 = jnp.asarray(np.stack([_frame(0, j) for j in range(N)]))

    def body(carry, xs):
        rb, frame, stack = carry
        t, te, tr, a, r = xs
        next_frame = jnp.stack(
            [jnp.full((N,), t + 1, jnp.uint8), jnp.arange(N, dtype=jnp.uint8)], 1
        )
        final = next_frame.at[:, 0].add(FINAL_OFFSET) if static.final_capacity else None
        rb = replay_add(static, rb, frame, a, r, te, tr, final_frame=final)
        new_stack = framestack_push(stack, next_frame, te | tr)
        return (rb, next_frame, new_stack), stack

    xs = (jnp.arange(T, dtype=jnp.uint8), term, trunc, action, reward)
    carry0 = (replay_init(static), frames0, framestack_init(frames0, K))
    (rb, _, _), stacks = jax.jit(lambda c, x: jax.lax.scan(body, c, x))(carry0, xs)
    return rb, np.asarray(stacks)


@pytest.mark.parametrize("final_capacity", [0, 2])
def test_wraparound_and_episode_boundaries(final_capacity):
    term, trunc, action, reward = _schedule()
    cap = 6
    static = ReplayStatic(
        capacity=cap,
        n_streams=N,
        frame_shape=(2,),
        stack=K,
        batch_size=6,
        final_capacity=final_capacity,
        sample_tries=32,  # half the window is truncated here; real runs reject ~1/episode_len
    )
    rb, acting_stacks = _fill(static, term, trunc, action, reward)
    stored_t = set(np.asarray(rb.frames)[:, :, 0].ravel().tolist())
    assert stored_t == set(range(T - cap, T)), "oldest entries must be overwritten"

    # batch_size <= (capacity - stack) * n_streams is enforced; draw many batches at once
    sample = jax.jit(lambda rb, k: replay_sample(static, rb, k))
    batches = [sample(rb, k) for k in jax.random.split(jax.random.key(0), 64)]
    b = jax.tree.map(lambda *x: np.concatenate(x), *batches)
    seen = set()
    for row in range(b.obs.shape[0]):
        t, j = int(b.obs[row, 0, -1]), int(b.obs[row, 1, -1])
        seen.add((t, j))
        # newest slot lacks its next frame; the oldest k-1 may reach overwritten frames
        assert T - 1 - (cap - K) <= t <= T - 2
        np.testing.assert_array_equal(b.obs[row], _ref_stack(t, j, term, trunc))
        np.testing.assert_array_equal(b.obs[row], acting_stacks[t, j])
        assert b.action[row] == action[t, j] and b.reward[row] == reward[t, j]
        assert b.terminated[row] == term[t, j] and b.truncated[row] == trunc[t, j]
        if trunc[t, j]:
            assert _available(t, j, trunc, final_capacity), "sampled a lost final frame"
            want = np.concatenate([b.obs[row][:, 1:], _frame(t + 1, j, True)[:, None]], 1)
            np.testing.assert_array_equal(b.next_obs[row], want)
        elif not term[t, j]:
            np.testing.assert_array_equal(b.next_obs[row], _ref_stack(t + 1, j, term, trunc))
    valid = {
        (t, j)
        for t in range(T - 1 - (cap - K), T - 1)
        for j in range(N)
        if not trunc[t, j] or _available(t, j, trunc, final_capacity)
    }
    assert seen == valid, "sampling must cover exactly the valid (time, stream) pairs"


def test_before_wrap_first_slot_starts_episode():
    static = ReplayStatic(capacity=8, n_streams=1, frame_shape=(2,), stack=4, batch_size=4)
    rb = replay_init(static)
    assert not bool(replay_can_sample(static, rb))
    add = jax.jit(lambda rb, f, z, b: replay_add(static, rb, f, z, z, b, b))
    for t in range(3):
        rb = add(rb, jnp.asarray(_frame(t, 0))[None], jnp.zeros(1), jnp.zeros(1, bool))
    assert bool(replay_can_sample(static, rb))
    b = jax.jit(lambda rb, k: replay_sample(static, rb, k))(rb, jax.random.key(0))
    times = np.asarray(b.obs)[:, 0, :]
    for row in times:  # stacks at t=0 or t=1, padded with the first frame
        assert row.tolist() in ([0, 0, 0, 0], [0, 0, 0, 1])


def test_static_validation():
    with pytest.raises(ValueError, match="capacity"):
        ReplayStatic(capacity=4, n_streams=1, frame_shape=(2,), stack=4, batch_size=1)
    with pytest.raises(ValueError, match="batch_size 100 exceeds"):
        ReplayStatic(capacity=10, n_streams=2, frame_shape=(2,), stack=4, batch_size=100)
    static = ReplayStatic(capacity=10, n_streams=2, frame_shape=(2,), stack=2, batch_size=4)
    rb = replay_init(static)
    zeros = jnp.zeros(2)
    with pytest.raises(ValueError, match="frame shape"):
        replay_add(static, rb, jnp.zeros((2, 3), jnp.uint8), zeros, zeros, zeros, zeros)
    with pytest.raises(ValueError, match="final_frame"):
        replay_add(
            static,
            rb,
            jnp.zeros((2, 2), jnp.uint8),
            zeros,
            zeros,
            zeros,
            zeros,
            final_frame=jnp.zeros((2, 2), jnp.uint8),
        )


# -- next_step autoreset: the call after an episode end is a reset call, stored as a slot ------

T2, CAP2 = 24, 10


def _next_step_schedule():
    """Episodes ``(length, end)`` per stream, each followed by one reset call (``autoreset``).

    Returns per-slot ``term``, ``trunc``, ``auto`` [T2, N] and ``episode`` [T2, N]: the episode
    that the slot's frame belongs to (a reset call's frame is the old episode's last one).
    """
    plans = (
        [(3, "trunc"), (2, "term"), (4, "trunc"), (1, "term"), (3, "trunc"), (2, "term"), (9, "")],
        [(1, "term"), (4, "trunc"), (2, "trunc"), (3, "term"), (2, "trunc"), (9, "")],
    )
    term, trunc, auto = (np.zeros((T2, N), bool) for _ in range(3))
    episode = np.zeros((T2, N), np.int32)
    for j, plan in enumerate(plans):
        t = 0
        for e, (length, end) in enumerate(plan):
            for i in range(length):
                if t >= T2:
                    break
                episode[t, j] = e
                if i == length - 1 and end:
                    (term if end == "term" else trunc)[t, j] = True
                t += 1
            if end and t < T2:
                auto[t, j], episode[t, j] = True, e
                t += 1
    return term, trunc, auto, episode


def test_next_step_autoreset_slots_bootstrap_and_never_cross_episodes():
    term, trunc, auto, episode = _next_step_schedule()
    static = ReplayStatic(
        capacity=CAP2, n_streams=N, frame_shape=(2,), stack=K, batch_size=8, sample_tries=32
    )
    action = np.zeros((T2, N), np.int32)
    reward = np.where(auto, 0.0, 1.0).astype(np.float32)

    def body(carry, xs):
        rb, frame, stack = carry
        t, te, tr, au, a, r = xs
        # the frame returned by call t is slot t+1's; a reset call returns a first frame
        next_frame = jnp.stack(
            [jnp.full((N,), t + 1, jnp.uint8), jnp.arange(N, dtype=jnp.uint8)], 1
        )
        rb = replay_add(static, rb, frame, a, r, te, tr, autoreset=au)
        return (rb, next_frame, framestack_push(stack, next_frame, au)), stack

    frames0 = jnp.asarray(np.stack([_frame(0, j) for j in range(N)]))
    carry0 = (replay_init(static), frames0, framestack_init(frames0, K))
    xs = (jnp.arange(T2, dtype=jnp.uint8), term, trunc, auto, action, reward)
    (rb, _, _), acting = jax.jit(lambda c, x: jax.lax.scan(body, c, x))(carry0, xs)
    acting = np.asarray(acting)

    sample = jax.jit(lambda rb, k: replay_sample(static, rb, k))
    batches = [sample(rb, k) for k in jax.random.split(jax.random.key(1), 64)]
    b = jax.tree.map(lambda *x: np.concatenate(x), *batches)
    seen = set()
    for row in range(b.obs.shape[0]):
        t, j = int(b.obs[row, 0, -1]), int(b.obs[row, 1, -1])
        seen.add((t, j))
        assert not auto[t, j], "a reset call is no transition"
        np.testing.assert_array_equal(b.obs[row], acting[t, j])
        assert b.reward[row] == 1.0
        assert b.terminated[row] == term[t, j] and b.truncated[row] == trunc[t, j]
        obs_t = b.obs[row, 0]
        assert (episode[obs_t, j] == episode[t, j]).all(), "stack spans two episodes"
        np.testing.assert_array_equal(b.next_obs[row][:, :-1], b.obs[row][:, 1:])
        assert int(b.next_obs[row, 0, -1]) == t + 1  # truncated too: the true last frame
        if not term[t, j]:
            nxt = b.next_obs[row, 0]
            assert (episode[nxt, j] == episode[t, j]).all(), "next stack spans two episodes"
    window = range(T2 - 1 - (CAP2 - K), T2 - 1)
    valid = {(t, j) for t in window for j in range(N) if not auto[t, j]}
    assert seen == valid and any(trunc[t, j] for t, j in seen)


# -- n-step returns ----------------------------------------------------------------------------

NS, GAMMA_NS = 3, 0.5
T3 = 15


def _nstep_schedule(mode):
    """One stream: rewards 1, 2, 4, ...; terminated at 4, truncated at 8 (see the test).

    ``next_step``: slots 5 and 9 are reset calls (``autoreset``); ``same_step``: they are the
    first steps of the next episodes.
    """
    reward = np.array([1, 2, 4, 1, 2, 0, 1, 2, 4, 0, 1, 1, 1, 1, 1], np.float32)[:, None]
    term, trunc, auto = (np.zeros((T3, 1), bool) for _ in range(3))
    term[4], trunc[8] = True, True
    if mode == "next_step":
        auto[[5, 9]] = True
    return term, trunc, auto, reward


def _nstep_ref(t, term, trunc, auto, reward, mode):
    """Independent reference: (return, discount, terminated, truncated, last step)."""
    done = term[:, 0] | trunc[:, 0]
    start = np.zeros(T3, bool)
    start[0] = True
    start[1:] = auto[:-1, 0] | (done[:-1] & ~auto[1:, 0])
    ret, k = 0.0, 0
    while True:
        ret += GAMMA_NS**k * reward[t + k, 0]
        last = t + k
        k += 1
        if k == NS or done[last] or auto[last + 1, 0] or start[last + 1]:
            break
    return ret, GAMMA_NS**k, bool(term[last, 0]), bool(trunc[last, 0]), last


@pytest.mark.parametrize("mode", ["next_step", "same_step"])
@pytest.mark.parametrize("cap", [20, 10])  # 10: the ring has wrapped
def test_nstep_returns_match_reference(mode, cap):
    term, trunc, auto, reward = _nstep_schedule(mode)
    same = mode == "same_step"
    static = ReplayStatic(
        capacity=cap, n_streams=1, frame_shape=(2,), stack=2, batch_size=6,
        final_capacity=2 if same else 0, sample_tries=32, n_step=NS,
    )  # fmt: skip

    def body(rb, xs):
        t, te, tr, au, r = xs
        frame = jnp.stack([t, jnp.uint8(0)])[None]
        final = jnp.stack([t + 101, jnp.uint8(0)])[None] if same else None  # true next frame
        rb = replay_add(static, rb, frame, jnp.zeros(1), r, te, tr, autoreset=au, final_frame=final)
        return rb, None

    xs = (jnp.arange(T3, dtype=jnp.uint8), term, trunc, auto, reward)
    rb = jax.jit(lambda x: jax.lax.scan(body, replay_init(static), x)[0])(xs)
    assert bool(replay_can_sample(static, rb))
    sample = jax.jit(lambda rb, k, g: replay_sample(static, rb, k, g))
    batches = [sample(rb, k, GAMMA_NS) for k in jax.random.split(jax.random.key(2), 64)]
    b = jax.tree.map(lambda *x: np.concatenate(x), *batches)
    assert b.discount.shape == b.reward.shape == (64 * 6,)
    seen = {}
    for row in range(b.obs.shape[0]):
        t = int(b.obs[row, 0, -1])
        ret, disc, te, tr, last = _nstep_ref(t, term, trunc, auto, reward, mode)
        assert not auto[t, 0]
        assert t <= T3 - 1 - NS, "the newest n_step slots have no complete window"
        np.testing.assert_allclose(b.reward[row], ret, rtol=1e-6)
        assert b.discount[row] == disc
        assert b.terminated[row] == te and b.truncated[row] == tr
        nxt = last + 1 + (100 if same and tr else 0)  # truncated: the true last frame
        if not te:
            assert b.next_obs[row, 0].tolist() == [last, nxt], (t, b.next_obs[row, 0])
        seen[t] = (float(b.reward[row]), float(b.discount[row]), bool(te), bool(tr))
    lo = 0 if cap > T3 else T3 - 1 - (cap - static.stack)
    assert set(seen) == {t for t in range(lo, T3 - NS) if not auto[t, 0]}
    # hand-computed windows (gamma 0.5): 1 + 0.5*2 + 0.25*4; terminated after the 2nd step;
    # truncated as 3rd, 2nd and 1st step
    hand = {0: (3.0, 0.125, False, False), 3: (2.0, 0.25, True, False),
            6: (3.0, 0.125, False, True), 7: (4.0, 0.25, False, True),
            8: (4.0, 0.5, False, True)}  # fmt: skip
    for t, want in ((t, w) for t, w in hand.items() if t >= lo):  # wrapped: t >= 6 kept
        assert seen[t] == want, (t, seen[t], want)


def test_nstep_validation():
    kw = dict(n_streams=1, frame_shape=(2,), stack=2, batch_size=2)
    with pytest.raises(ValueError, match="n_step must be >= 1"):
        ReplayStatic(capacity=10, n_step=0, **kw)
    with pytest.raises(ValueError, match="stack \\+ n_step"):
        ReplayStatic(capacity=4, n_step=3, **kw)
    with pytest.raises(ValueError, match="n_step - 1"):
        ReplayStatic(capacity=6, n_step=4, **{**kw, "batch_size": 2})
    static = ReplayStatic(capacity=10, n_step=3, **kw)
    with pytest.raises(ValueError, match="needs gamma"):
        replay_sample(static, replay_init(static), jax.random.key(0))
