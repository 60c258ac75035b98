"""Registry of named reward systems.

A reward system is ``fn(inputs: RewardInputs, hyper: RewardHyper) -> (reward, terms)`` where
``terms`` is a dict of named float32 scalars (logged as ``reward/<name>``) and ``reward`` their
sum or the system's own combination. Register one with ``@register_reward("name")``; the
registry is a plain dict that rejects duplicates and lists the known names on a miss.

A reward's traced weights are the shared :class:`RewardHyper` (the report's systems), or its
own: ``@register_reward("name", hyper=MyWeights)`` with ``MyWeights`` a ``flax.struct``
dataclass whose fields all have defaults. The task then carries ``MyWeights()`` as its
``hyper.reward``, so every field is a key of its own (``task.reward.<field>``: overridden and
swept like any traced key, vmapped in one compile).

A reward declares the hyper fields it reads (``reads=("found", "collision", "step")``) and
those it reads only through the lidar (``lidar_reads``): a task asked to sweep a weight its
reward never reads refuses (the inert-key rule, ``homing_jax/contract.py``). With its own
``hyper`` a reward reads every field of it unless ``reads`` says otherwise; ``reads=None`` with
the shared weights (the default for a user reward) means "may read any field": nothing is
refused.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable, Mapping
from typing import Any

import jax
import jax.numpy as jnp

from homing_jax.errors import UserError
from homing_jax.registry import Registry
from homing_jax.rewards.inputs import RewardHyper, RewardInputs

RewardFn = Callable[[RewardInputs, Any], tuple[jax.Array, dict[str, jax.Array]]]
_REWARDS = Registry("reward")  # the one registry mechanism (homing_jax/registry.py)
# name -> (fields read, fields read only through the lidar); None: undeclared (any field)
_READS: dict[str, tuple[tuple[str, ...], tuple[str, ...]] | None] = {}
_HYPER: dict[str, type] = {}  # name -> its weights' class (RewardHyper unless declared)


def register_reward(
    name: str,
    *,
    overwrite: bool = False,
    replace: bool = False,
    reads: tuple[str, ...] | None = None,
    lidar_reads: tuple[str, ...] = (),
    hyper: type | None = None,
) -> Callable[[RewardFn], RewardFn]:
    """Decorator registering ``fn`` under ``name``.

    Args:
        name: the name used in configs (``reward=name``).
        overwrite, replace: replace an existing entry (for interactive re-definition) instead
            of raising (``replace`` as in every other registry; ``overwrite`` kept).
        reads: the hyper fields the reward reads (None: undeclared, any field may act).
        lidar_reads: those of ``reads`` that act only through the lidar ranges (inert in an
            observation mode without a lidar).
        hyper: the reward's own traced weights, a ``flax.struct`` dataclass class whose fields
            all have defaults (None: the shared :class:`RewardHyper`). Its fields become the
            keys ``task.reward.<field>``; ``reads`` defaults to all of them.

    Raises:
        UserError (a ``ValueError``): ``name`` is already registered and ``overwrite`` is
            False; ``name`` is not a string (``@register_reward`` without ``("name")``);
            ``reads`` or ``lidar_reads`` names a field that the weights (``hyper`` or
            :class:`RewardHyper`) lack, or ``lidar_reads`` one not in ``reads``; ``hyper`` is
            not a dataclass with defaults; the decorated object is not callable.
    """
    if callable(name) or not isinstance(name, str) or not name:
        what = getattr(name, "__name__", None)
        got = f"the function {what}" if callable(name) and what else repr(name)
        raise UserError(
            f'register_reward needs a name: write @register_reward("my_reward") (got {got}; '
            "a bare @register_reward registers nothing)"
        )
    if isinstance(reads, str) or isinstance(lidar_reads, str):
        raise UserError(f"reward '{name}': reads and lidar_reads must be tuples of field names")
    weights = RewardHyper if hyper is None else _check_hyper(name, hyper)
    if hyper is not None and reads is None:
        reads = tuple(weights.__dataclass_fields__)
    if reads is not None:
        fields = tuple(weights.__dataclass_fields__)
        unknown = [f for f in (*reads, *lidar_reads) if f not in fields]
        if unknown:
            raise UserError(
                f"reward '{name}': reads names {', '.join(map(repr, unknown))}, not fields of "
                f"the reward weights; known: {', '.join(fields)}"
            )
    if reads is not None and set(lidar_reads) - set(reads):
        raise UserError(f"reward '{name}': lidar_reads {lidar_reads} must be among reads")

    def deco(fn: RewardFn) -> RewardFn:
        if not callable(fn):
            raise UserError(
                f"reward '{name}': register_reward decorates a function "
                f"fn(inputs, hyper) -> (reward, terms), got {_describe(fn)}"
            )
        _REWARDS.register(name, fn, replace=overwrite or replace)
        _READS[name] = None if reads is None else (tuple(reads), tuple(lidar_reads))
        _HYPER[name] = weights
        return fn

    return deco


def _check_hyper(name: str, hyper: Any) -> type:
    # a class of traced weights the task can build with no arguments and vmap over
    if not (isinstance(hyper, type) and dataclasses.is_dataclass(hyper)):
        raise UserError(
            f"reward '{name}': hyper must be a flax.struct dataclass class of its weights "
            f"(@flax.struct.dataclass class MyWeights: w: float = 1.0), got {hyper!r}"
        )
    try:
        leaves = jax.tree.leaves(hyper())
    except TypeError as e:
        raise UserError(
            f"reward '{name}': every field of {hyper.__name__} needs a default ({e})"
        ) from None
    if not leaves or not all(isinstance(x, int | float) or hasattr(x, "dtype") for x in leaves):
        raise UserError(
            f"reward '{name}': {hyper.__name__} must be a flax.struct dataclass of numbers "
            "(its fields are traced and vmapped)"
        )
    return hyper


def reward_hyper(name: str) -> type:
    """The class of reward ``name``'s traced weights (:class:`RewardHyper` unless it declared
    its own ``hyper``); ``reward_hyper(name)()`` is its default value."""
    get_reward(name)
    return _HYPER.get(name, RewardHyper)


def reward_reads(name: str) -> tuple[tuple[str, ...], tuple[str, ...]] | None:
    """``(reads, lidar_reads)`` that reward ``name`` declared, or None (undeclared)."""
    get_reward(name)
    return _READS.get(name)


def get_reward(name: str) -> RewardFn:
    """Return the reward system called ``name``.

    Raises:
        KeyError: unknown name; the message lists the known ones.
    """
    return _REWARDS.get(name)


def unread_reward_fields(name: str, hyper_cls: Any, has_lidar: bool) -> dict[str, str]:
    """Fields of the dataclass ``hyper_cls`` that reward ``name`` never reads -> the reason
    (``{obs}`` in a reason stands for the task's observation mode); ``{}`` when undeclared."""
    declared = _READS.get(name) if name in _REWARDS else None
    if declared is None:
        return {}
    reads, lidar_reads = declared
    out = {
        f: f"task.reward.{f} is not read by reward '{name}'; choose a reward that reads it"
        for f in hyper_cls.__dataclass_fields__
        if f not in reads
    }
    if not has_lidar:
        for f in lidar_reads:
            out[f] = (
                f"task.reward.{f} is read by reward '{name}' only from the lidar and "
                "obs='{obs}' has none; use a lidar observation (obs='lidar') to sweep it"
            )
    return out


def _describe(x: Any) -> str:
    if isinstance(x, jax.Array | jax.ShapeDtypeStruct) or hasattr(x, "dtype"):
        return f"an array of shape {tuple(x.shape)} and dtype {x.dtype}"
    return f"a Python {type(x).__name__}"


def _is_float_scalar(x: Any) -> bool:
    # An array (not a Python number: those cannot depend on the inputs) of shape () and a float
    # dtype; under vmap a reward sees one robot, so its reward is a scalar there.
    return (
        (isinstance(x, jax.Array) or hasattr(x, "dtype"))
        and tuple(x.shape) == ()
        and jnp.issubdtype(x.dtype, jnp.floating)
    )


def check_reward_output(name: str, out: Any) -> tuple[jax.Array, dict[str, jax.Array]]:
    """Check what reward ``name`` returned for one robot: ``(reward, terms)``.

    ``reward`` must be a float array of shape ``()`` and ``terms`` a dict of such arrays keyed
    by strings. The checks read only shapes and dtypes, so under ``jit`` they run once, while
    tracing.

    Raises:
        UserError: the message names the reward, what it returned and what is expected.
    """
    expected = "(reward, terms): a float32 scalar array and a dict of float32 scalar arrays"
    if not isinstance(out, tuple) or len(out) != 2:
        got = f"a tuple of {len(out)}" if isinstance(out, tuple) else _describe(out)
        raise UserError(f"reward '{name}' returned {got}; expected {expected}")
    reward, terms = out
    if not _is_float_scalar(reward):
        raise UserError(
            f"reward '{name}' returned a reward that is {_describe(reward)}; expected a float "
            "scalar array of shape () (one robot: use jnp operations, e.g. jnp.float32(1.0) "
            "or jnp.where(...), not Python floats)"
        )
    if not isinstance(terms, Mapping):
        raise UserError(
            f"reward '{name}' returned terms that are {_describe(terms)}; expected {expected} "
            "(an empty dict when there are no terms)"
        )
    for k, v in terms.items():
        if not isinstance(k, str) or not _is_float_scalar(v):
            raise UserError(
                f"reward '{name}': term {k!r} is {_describe(v)}; expected a float scalar array "
                "of shape () keyed by a string"
            )
    return reward, dict(terms)


def checked_reward(name: str) -> RewardFn:
    """The reward called ``name``, wrapped so that its output is checked when traced.

    Use this where a task calls its reward: a wrong return (a Python float, a batched array,
    no terms dict) or a traced value turned into a Python one (``float(x)``, ``if x:``) then
    fails with a message naming the reward instead of deep inside JAX.

    Raises:
        KeyError: unknown name; the message lists the known ones.
    """
    fn = get_reward(name)

    @functools.wraps(fn)
    def checked(inputs: RewardInputs, hyper: Any) -> tuple[jax.Array, dict[str, jax.Array]]:
        try:
            out = fn(inputs, hyper)
        except (jax.errors.ConcretizationTypeError, jax.errors.TracerIntegerConversionError) as e:
            raise UserError(
                f"reward '{name}' turns a traced value into a Python value (float(), int(), "
                f"bool() or an `if` on an array); use jnp.where: {str(e).splitlines()[0]}"
            ) from e
        return check_reward_output(name, out)

    return checked


def list_rewards() -> list[str]:
    """Names of the registered reward systems."""
    return _REWARDS.names()
