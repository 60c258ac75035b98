"""Trace a function's Python once and replay the recorded program (for vmapped calls).

Tracing ``jax.vmap(f)`` runs ``f``'s Python under the batching trace: for an MJX program that is
most of the host time before XLA compiles anything. A caller that needs the program twice at
different batch sizes (``homing-jax eval``: once to read its LAPACK batch sizes, then at the
call's run count) can trace ``f`` once unbatched and replay the recorded equations under
``vmap``: the replay runs JAX's batching rules only, not the Python again (the greedy test of a
DQN homing learner on 2 CPU cores: 2.5 s to trace, 2.8 s to replay at 3 runs and lower, against
6-7 s for each vmapped trace).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
from jax.extend import core


def traced_once(fn: Callable, *example: Any) -> tuple[core.ClosedJaxpr, Callable]:
    """``fn`` traced once at ``example``'s shapes and dtypes: ``(closed_jaxpr, replay)``.

    ``replay(*args)`` computes ``fn(*args)`` for arguments of the example's pytree structure,
    shapes and dtypes by binding the recorded equations (so it may be vmapped or jitted like
    ``fn``); its output has ``fn``'s pytree structure.

    Raises:
        ValueError: ``replay`` called with another pytree structure than the example's.
    """
    closed, shape = jax.make_jaxpr(fn, return_shape=True)(*example)
    in_tree, out_tree = jax.tree.structure(example), jax.tree.structure(shape)
    run = core.jaxpr_as_fun(closed)

    def replay(*args: Any) -> Any:
        leaves, tree = jax.tree.flatten(args)
        if tree != in_tree:
            raise ValueError(f"replay of {getattr(fn, '__name__', fn)!r}: arguments {tree}, "
                             f"traced with {in_tree}")  # fmt: skip
        return jax.tree.unflatten(out_tree, run(*leaves))

    return closed, replay


__all__ = ["traced_once"]
