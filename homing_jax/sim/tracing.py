"""Trace a function's Python once and replay the recorded equations.

Tracing an MJX program runs MJX's Python (its per-body grouping, index tables and tree
operations) for every physics step and kinematics pass it contains, in every program that
contains one: most of the host time before XLA compiles anything. Binding the recorded
equations again (``jax.extend.core.jaxpr_as_fun``) gives the same equations, so the same
program and the same numbers, without that Python. Two tools:

* :func:`traced_once` -- trace ``fn`` once at an example's shapes and get the jaxpr (to read it)
  and a replay (to vmap or jit it). ``homing-jax eval`` reads a test's LAPACK batch sizes off
  the jaxpr of one run and vmaps the replay over the call's runs, instead of two vmapped traces
  (the CLI-threads eval test alone: 63 s before, 50 s after on 2 CPU cores;
  ``benchmarks/RESULTS.md``).
* :func:`replayed` -- ``fn`` with a process-wide cache of its jaxprs, keyed by its arguments'
  pytree structure, shapes and dtypes: the physics step and kinematics of ``sim/robot.py`` and
  the tasks, so the second program of a process that steps the same scene reuses the first's
  trace (tracing and lowering a homing program take 0.59-0.69x as long, 1.2-1.9 s less on 2
  CPU cores: ``benchmarks/trace_cache.py``). Bit for bit the same results: the replay binds
  the recorded primitives where the Python would have bound them (unlike a nested
  ``jax.jit``, whose batching under ``vmap`` moves batch axes and changes float rounding).
"""

from __future__ import annotations

import collections
import functools
import threading
from collections.abc import Callable
from typing import Any

import jax
from jax.extend import core

# distinct (function, argument structure, shapes) a process keeps: a few scenes and batch
# shapes each; the oldest is dropped beyond this
CACHE_SIZE = 32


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


_cache: collections.OrderedDict = collections.OrderedDict()
_lock = threading.Lock()
stats = {"hits": 0, "misses": 0}  # of every replayed function together (tests read them)
enabled = [True]  # [False]: every replayed function calls its function (benchmarks compare)


def _config_key() -> tuple:
    # the settings that change what tracing emits
    c = jax.config
    return (c.jax_enable_x64, c.jax_default_matmul_precision, c.jax_numpy_dtype_promotion)


def replayed(fn: Callable) -> Callable:
    """``fn`` whose jaxpr is traced once per argument structure, shape and dtype, then replayed.

    Called with no tracer among its arguments (eagerly) or under ``jax.disable_jit``, it is
    ``fn`` itself. Inside a trace it binds the cached jaxpr of ``fn`` at the arguments' abstract
    values (tracing it on the first such call): the same equations as calling ``fn``. ``fn``
    must be a pure function of its arguments alone: the cache key is ``fn`` and its arguments'
    pytree structure (static fields included), shapes and dtypes, so a closure over arrays or
    settings that differ between calls, or a Python branch on a global, would replay a stale
    trace. ``mujoco.mjx.step`` and ``mujoco.mjx.kinematics`` qualify: everything they read is
    in the model and data.
    """

    @functools.wraps(fn)
    def wrapped(*args: Any) -> Any:
        leaves, tree = jax.tree.flatten(args)
        if (
            not enabled[0]
            or jax.config.jax_disable_jit
            or not any(isinstance(x, jax.core.Tracer) for x in leaves)
        ):
            return fn(*args)
        avals = tuple(jax.typeof(x) for x in leaves)
        key = (fn, tree, avals, _config_key())
        with _lock:
            hit = _cache.get(key)
            if hit is not None:
                _cache.move_to_end(key)
        if hit is None:
            spec = [jax.ShapeDtypeStruct(a.shape, a.dtype, weak_type=a.weak_type) for a in avals]
            _, hit = traced_once(fn, *jax.tree.unflatten(tree, spec))
            with _lock:
                _cache[key] = hit
                while len(_cache) > CACHE_SIZE:
                    _cache.popitem(last=False)
                stats["misses"] += 1
        else:
            stats["hits"] += 1
        return hit(*args)

    return wrapped


def clear_cache() -> None:
    """Forget every cached jaxpr of :func:`replayed` functions."""
    with _lock:
        _cache.clear()


__all__ = ["CACHE_SIZE", "clear_cache", "enabled", "replayed", "stats", "traced_once"]
