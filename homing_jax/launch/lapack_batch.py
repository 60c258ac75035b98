"""How many vmapped runs one XLA:CPU call may batch without jaxlib's LAPACK deadlock.

MJX factorises the mass matrix (``smooth.factor_m``) and the Newton solver's Hessian with
``jax.scipy.linalg.cho_factor`` at every physics step, so every batched simulation contains
batched ``cholesky`` (LAPACK ``potrf``) and ``triangular_solve`` (``trsm``) calls. On CPU,
jaxlib's LAPACK kernels split a batch over XLA's intra-op thread pool once
``batch x flop_per_matrix >= 200000`` and then *block* the calling thread until the pieces
finish. XLA runs independent thunks concurrently on that same pool: when as many such kernels
as the pool has threads (2 on a 2-core host) start at once, every thread waits for pieces
queued behind it, and the program hangs at 0 % CPU (``homing-jax eval`` of a 36-run DQN sweep:
36 runs x 100 test robots = 3600 Cholesky factorisations of 8 x 8 per step). Below the
threshold the kernel runs serially on the calling thread and cannot block, so a call is safe
when every LAPACK kernel in its program stays below it: :func:`safe_runs_per_call` reads the
batch sizes off the program's jaxpr.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import jax
from jax.extend import core

# jaxlib/cpu/lapack_kernels.cc: GetLapackBatchChunkSize's kMinWorkPerTask; a batch whose
# estimated flop count is below it runs on the calling thread.
SERIAL_FLOP = 200_000


def _cost(name: str, shapes: list[tuple[int, ...]], params: dict) -> tuple[int, int] | None:
    """``(batch, flop per matrix)`` of a LAPACK-backed primitive, as jaxlib estimates it."""
    if not shapes or len(shapes[0]) < 2:
        return None
    if name == "triangular_solve":  # (a, b): the batch and flop count follow b
        b = shapes[1]
        m, n = b[-2], b[-1]
        return math.prod(b[:-2]), m * n * (m if params.get("left_side") else n)
    x = shapes[0]
    m, n = x[-2], x[-1]
    k = min(m, n)
    flop = {
        "cholesky": m * m * m // 3,
        "lu": m * n * k,
        "geqrf": 2 * m * n * k - 2 * k**3 // 3,
        "qr": 2 * m * n * k - 2 * k**3 // 3,
        "svd": 10 * m * n * k,
    }.get(name)
    if flop is None and name in (
        "eigh",
        "eig",
        "schur",
        "hessenberg",
        "tridiagonal",
        "householder_product",
        "ormqr",
        "geqp3",
    ):
        flop = 10 * m * n * k  # no cheaper than an SVD: an overestimate only shrinks calls
    return None if flop is None else (math.prod(x[:-2]), flop)


def _sub_jaxprs(params: dict):
    for v in params.values():
        for item in v if isinstance(v, (tuple, list)) else (v,):
            if isinstance(item, core.ClosedJaxpr):
                yield item.jaxpr
            elif isinstance(item, core.Jaxpr):
                yield item


def lapack_calls(jaxpr: Any) -> list[tuple[str, int, int]]:
    """Every LAPACK-backed call of a jaxpr (nested ones included): ``(name, batch, flop)``."""
    out = []
    for eqn in jaxpr.eqns:
        shapes = [tuple(getattr(v.aval, "shape", ())) for v in eqn.invars]
        c = _cost(eqn.primitive.name, shapes, eqn.params)
        if c is not None:
            out.append((eqn.primitive.name, *c))
        for sub in _sub_jaxprs(eqn.params):
            out.extend(lapack_calls(sub))
    return out


def safe_runs_for_jaxpr(jaxpr: Any) -> int | None:
    """Runs per call that keep LAPACK on one thread, from the jaxpr of *one* run's program.

    Args:
        jaxpr: the program of one run (unbatched, or vmapped over a batch of one run).

    Returns:
        As :func:`safe_runs_per_call`.
    """
    if jax.default_backend() != "cpu":
        return None
    calls = lapack_calls(jaxpr)
    if not calls:
        return None
    per_run = max(batch * flop for _, batch, flop in calls)
    return max(1, (SERIAL_FLOP - 1) // max(per_run, 1))


def safe_runs_per_call(batched_fn: Callable, *one_run: Any) -> int | None:
    """Runs per call of ``batched_fn`` (vmapped over runs) that keep LAPACK on one thread.

    Args:
        batched_fn: the vmapped program, e.g. ``jax.vmap(trainer.evaluate)``.
        *one_run: its arguments for a batch of one run (leading axis 1).

    Returns:
        The largest run count whose every LAPACK kernel stays below :data:`SERIAL_FLOP`
        (at least 1), or None when the program has no LAPACK call or the backend is not CPU
        (no limit).
    """
    if jax.default_backend() != "cpu":
        return None
    return safe_runs_for_jaxpr(jax.make_jaxpr(batched_fn)(*one_run).jaxpr)
