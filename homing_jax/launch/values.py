"""Values of overrides: checked and cast per leaf, set into hyper pytrees by dotted path.

Which keys are static, traced or refused is :mod:`homing_jax.launch.overrides`'s; this module
only checks values (finite, signs of rate-like keys, shapes, integers) and writes them.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any

import jax
import numpy as np

from homing_jax.engine.loop import hyper_leaves


def _must_be_non_negative(key: str) -> bool:
    # Learning rates and epsilons (exploration, Adam) are never negative. Match whole
    # "_"-separated tokens so that e.g. "world_size" is not taken for a rate.
    for part in key.lower().replace("-", "_").split("."):
        tokens = part.split("_")
        if "lr" in tokens or any(t.startswith("eps") for t in tokens) or "learning" in tokens:
            return True
    return False


_UNIT_KEYS = ("gamma", "eps_start", "eps_end")  # a discount, exploration epsilons: [0, 1]
# Widths, radii, periods and norms whose zero or negative value means nothing (a division by
# it, a target never reached, a period never ending): > 0.
_POSITIVE_KEYS = (
    "sigma",
    "eta",
    "target_radius_m",
    "target_period",
    "max_grad_norm",
    "huber_delta",
    "table_step_deg",
)


def _range(key: str, arr: np.ndarray) -> str | None:
    """What ``key``'s value must be when ``arr`` is outside its certain range, else None."""
    leaf = key.rsplit(".", 1)[-1]
    if leaf in _UNIT_KEYS and np.any((arr < 0) | (arr > 1)):
        return "in [0, 1]"
    if leaf in _POSITIVE_KEYS and np.any(arr <= 0):
        return "> 0"
    if (_must_be_non_negative(key) or leaf.startswith("noise_")) and np.any(arr < 0):
        return ">= 0"  # rates, epsilons and noise standard deviations
    return None


def check_static_value(key: str, value: Any) -> None:
    """Generic checks on a static override: finite, and within the range its name makes
    certain (discounts and exploration epsilons in [0, 1]; widths, radii, periods and norms
    > 0; rates, epsilons and noise levels >= 0)."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        return
    if isinstance(value, float) and not math.isfinite(value):
        raise ValueError(f"override '{key}' must be finite, got {value}")
    if (want := _range(key, np.asarray(value))) is not None:
        raise ValueError(f"override '{key}' must be {want}, got {value}")


def coerce_hyper_value(key: str, value: Any, default: Any) -> np.ndarray:
    """Check a hyper override against its default leaf and cast it to the leaf's dtype.

    Raises:
        ValueError: not numeric, not finite, wrong shape, fractional for an integer leaf, or
            negative for a rate-like key; the message names the key.
    """
    arr = np.asarray(value)
    ref = np.asarray(jax.device_get(default))
    if arr.dtype.kind not in "biuf" or (arr.dtype.kind == "b") != (ref.dtype.kind == "b"):
        want = "true or false" if ref.dtype.kind == "b" else "numeric"
        raise ValueError(f"override '{key}' must be {want}, got {value!r}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"override '{key}' must be finite, got {value!r}")
    if (want := _range(key, arr)) is not None:
        raise ValueError(f"override '{key}' must be {want}, got {value!r}")
    try:
        arr = np.broadcast_to(arr, ref.shape)
    except ValueError:
        raise ValueError(f"override '{key}' has shape {arr.shape}, expected {ref.shape}") from None
    if ref.dtype.kind in "iu" and np.any(arr != np.round(arr)):
        raise ValueError(f"override '{key}' must be an integer, got {value!r}")
    return arr.astype(ref.dtype)


def _set_path(node: Any, parts: list[str], value: Any) -> Any:
    if not parts:
        return value
    head, rest = parts[0], parts[1:]
    if dataclasses.is_dataclass(node):
        return dataclasses.replace(node, **{head: _set_path(getattr(node, head), rest, value)})
    if isinstance(node, Mapping):
        key = next(k for k in node if str(k) == head)
        return {**node, key: _set_path(node[key], rest, value)}
    if isinstance(node, tuple) and hasattr(node, "_replace"):
        return node._replace(**{head: _set_path(getattr(node, head), rest, value)})
    if isinstance(node, list | tuple):
        items = list(node)
        items[int(head)] = _set_path(items[int(head)], rest, value)
        return type(node)(items)
    raise TypeError(f"cannot set '{head}' inside {type(node).__name__}")


def apply_hyper(hyper: Any, overrides: Mapping[str, Any]) -> Any:
    """Return ``hyper`` with dotted ``overrides`` applied (checked and cast per leaf)."""
    leaves = hyper_leaves(hyper)
    for key, value in overrides.items():
        if key not in leaves:
            known = ", ".join(sorted(leaves))
            raise KeyError(f"unknown hyper key '{key}'; known: {known}")
        hyper = _set_path(hyper, key.split("."), coerce_hyper_value(key, value, leaves[key]))
    return hyper
