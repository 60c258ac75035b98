"""What a preset's keys are: every static and traced key with its default, type and help.

The help of a key is read from the Google-style docstring of the class or function that
declares it: the ``Attributes:`` section of a ``*Static`` / ``*Hyper`` dataclass, or the
``Args:`` section of a preset function. ``homing-jax show PRESET`` prints this table.
"""

from __future__ import annotations

import dataclasses
import inspect
import re
from typing import Any

import jax
import numpy as np

from homing_jax.launch import presets

_SECTION = re.compile(r"^(Attributes|Args|Arguments):\s*$")
_ENTRY = re.compile(r"^([\w\s,/*]+?)(?:\s*\([^)]*\))?:\s*(.*)$")


def docstring_fields(obj: Any) -> dict[str, str]:
    """Field name -> one-paragraph help from ``obj``'s ``Attributes:`` / ``Args:`` sections.

    An entry naming several fields (``a, b: ...`` or ``a / b: ...``) gives each the same help.
    """
    doc = inspect.getdoc(obj) or ""
    out: dict[str, str] = {}
    lines = doc.splitlines()
    i = 0
    while i < len(lines):
        if not _SECTION.match(lines[i].strip()):
            i += 1
            continue
        i += 1
        names: list[str] = []
        while i < len(lines) and (not lines[i].strip() or lines[i].startswith(" ")):
            line = lines[i]
            # an entry is indented one level ("    name: help"), its continuation lines deeper
            m = _ENTRY.match(line.strip()) if not line.startswith(" " * 5) else None
            if m:
                names = [n.strip(" *") for n in re.split(r"[,/]", m.group(1)) if n.strip()]
                for n in names:
                    out[n] = m.group(2).strip()
            elif names and line.strip():
                for n in names:
                    out[n] = f"{out[n]} {line.strip()}".strip()
            i += 1
    return out


def _type_name(value: Any) -> str:
    if value is None:
        return "None"
    if hasattr(value, "dtype") and hasattr(value, "shape"):
        shape = "".join(f"[{n}]" for n in np.shape(value))
        return f"{np.dtype(value.dtype).name}{shape}"
    return type(value).__name__


def _traced_type(leaf: Any) -> str:
    # What the program sees: a Python float leaf is traced as float32 (JAX's default dtype).
    arr = np.asarray(leaf)
    shape = "".join(f"[{n}]" for n in arr.shape)
    return f"{np.dtype(jax.dtypes.canonicalize_dtype(arr.dtype)).name}{shape}"


def _short(value: Any) -> str:
    if hasattr(value, "dtype") and hasattr(value, "shape"):
        value = np.asarray(value).tolist()
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _static_rows(preset: presets.Preset, trainer: Any) -> list[dict[str, str]]:
    keys, _ = presets.static_keys(preset, trainer)
    static = getattr(trainer, "static", None)
    fields = (
        {f.name for f in dataclasses.fields(static)} if dataclasses.is_dataclass(static) else set()
    )
    params = inspect.signature(preset.fn).parameters
    helps = {**(docstring_fields(type(static)) if fields else {}), **docstring_fields(preset.fn)}
    rows = []
    for key in sorted(keys):
        p = params.get(key)
        if p is not None and p.default is not inspect.Parameter.empty:
            default = p.default
        elif key in fields:
            default = getattr(static, key)
        else:
            default = None
        rows.append({"key": key, "kind": "static", "default": _short(default),
                     "type": _type_name(default), "help": helps.get(key, "")})  # fmt: skip
    return rows


def _hyper_rows(hyper: Any) -> list[dict[str, str]]:
    rows = []
    for key, leaf in presets.hyper_leaves(hyper).items():
        *parents, last = key.split(".")
        node = hyper
        for part in parents:  # the object declaring the leaf holds its help
            node = node[part] if isinstance(node, dict) else getattr(node, part, None)
        help_ = docstring_fields(type(node)).get(last, "") if node is not None else ""
        rows.append({"key": key, "kind": "traced", "default": _short(leaf),
                     "type": _traced_type(leaf), "help": help_})  # fmt: skip
    return rows


def describe_preset(name: str) -> list[dict[str, str]]:
    """Rows ``{key, kind, default, type, help}`` for every static then traced key of ``name``.

    Traced defaults are the preset's own (its hyper overrides applied to the trainer's).

    Raises:
        KeyError: unknown preset; the message lists the known ones.
    """
    preset = presets.get_preset(name)
    trainer, preset_hyper = preset.build()
    hyper = presets.apply_hyper(trainer.default_hyper(), preset_hyper)
    return _static_rows(preset, trainer) + _hyper_rows(hyper)


def format_rows(rows: list[dict[str, str]], width: int = 100) -> str:
    """The rows as aligned text: ``key  kind  type  default  help`` (help wrapped)."""
    import textwrap

    cols = ("key", "kind", "type", "default")
    w = {c: max([len(c), *(len(r[c]) for r in rows)]) for c in cols}
    head = "  ".join(c.ljust(w[c]) for c in cols) + "  help"
    indent = sum(w.values()) + 2 * len(cols)
    lines = [head, "-" * min(width, len(head) + 20)]
    for r in rows:
        left = "  ".join(r[c].ljust(w[c]) for c in cols) + "  "
        wrapped = textwrap.wrap(r["help"], max(30, width - indent)) or [""]
        lines.append(left + wrapped[0])
        lines += [" " * indent + more for more in wrapped[1:]]
    return "\n".join(lines)


__all__ = ["describe_preset", "docstring_fields", "format_rows"]
