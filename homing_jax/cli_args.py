"""``key=value`` arguments of the command line: parsed without importing JAX."""

from __future__ import annotations

import json


def parse_value(raw: str) -> object:
    """One override value: TOML (``3e-4``, ``[1, 2]``, ``true``, ``{a = 1}``), else JSON
    (``{"hidden_sizes": [256, 256]}``), else the string itself (``simple``).

    An integral float written with an exponent (``1e5``) becomes an int, so that counts such
    as ``replay_size=1e5`` read as the ints they mean.
    """
    import tomllib

    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        if raw.strip()[:1] not in ("{", "["):
            return raw
        try:
            return json.loads(raw)
        except json.JSONDecodeError as e:
            raise ValueError(f"value {raw!r} is neither TOML nor JSON ({e})") from None
    if isinstance(value, float) and value.is_integer() and "e" in raw.lower():
        return int(value)
    return value


def parse_assignments(items: list[str]) -> dict[str, object]:
    """``["lr=3e-4", "reward=simple", "sizes=[1, 2]"]`` -> dict; values by :func:`parse_value`.

    Raises:
        ValueError: an item without ``=`` or a key, or a bracketed value that does not parse.
    """
    out: dict[str, object] = {}
    for item in items:
        key, sep, raw = item.partition("=")
        if not sep or not key:
            raise ValueError(f"expected key=value, got '{item}'")
        out[key.strip()] = parse_value(raw)
    return out
