"""How a spec differs from the one a run was started with (the message of a refused resume)."""

from __future__ import annotations

from typing import Any


def _flat(d: Any, prefix: str = "") -> dict[str, Any]:
    if not isinstance(d, dict):
        return {prefix: d}
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{prefix}.{k}" if prefix else str(k)
        if isinstance(v, dict) and v:
            out.update(_flat(v, key))
        else:
            out[key] = v
    return out


def spec_diff(saved: dict[str, Any], new: dict[str, Any], most: int = 4) -> str | None:
    """The keys in which spec ``new`` differs from the ``saved`` one, each with both values
    (``overrides.learner.lr = 0.001 here, 0.0003 in the run``), or None when they are equal."""
    if saved == new:
        return None
    a, b = _flat(saved), _flat(new)
    missing = object()
    parts = []
    for key in sorted(set(a) | set(b)):
        old, now = a.get(key, missing), b.get(key, missing)
        if old == now:
            continue
        here = "absent here" if now is missing else f"{now!r} here"
        there = "absent in the run" if old is missing else f"{old!r} in the run"
        parts.append(f"{key} = {here}, {there}")
    if not parts:  # equal leaves, other nesting: name the whole
        return "its structure"
    more = f" (and {len(parts) - most} more)" if len(parts) > most else ""
    return "; ".join(parts[:most]) + more
