"""What a preset's keys are: every static and traced key with its default, type and help.

The help of a key is read from the Google-style docstring of the class or function that
declares it: the ``Attributes:`` section of a ``*Static`` / ``*Hyper`` dataclass, or the
``Args:`` section of a preset function. ``homing-jax show PRESET`` prints this table.
"""

from __future__ import annotations

import dataclasses
import inspect
import re
import sys
from typing import Any

import jax
import numpy as np

from homing_jax.engine.loop import hyper_leaves
from homing_jax.engine.trainer_types import preset_info, program_parts
from homing_jax.launch import overrides, presets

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


_AS_IN = re.compile(r"^(?:as in|see|like)\s+``(\w+)(?:\.(\w+))?``\.?$", re.IGNORECASE)


def _part_classes(trainer: Any) -> list[type]:
    # the static dataclasses of the built parts: the classes that document their own fields
    pp = program_parts(trainer)
    statics = [pp.static, *(getattr(p, "static", None) for p in (pp.learner, pp.task))]
    statics.append(getattr(statics[0], "exploration", None))  # the schedule's own fields
    out = [type(s) for s in statics if dataclasses.is_dataclass(s)]
    # a class's inherited fields read as their declaring class documents them
    return out + [b for c in out for b in c.__mro__[1:] if dataclasses.is_dataclass(b)]


def field_helps(owners: list[Any], documented: list[type]) -> dict[str, str]:
    """Field -> help from the docstrings of ``owners`` (later ones win), each field's own.

    A help that only points elsewhere (``as in ``DQNStatic``.``) is replaced by the help that
    class gives the field, and a field an owner lists without help gets the help of the first
    class of ``documented`` that has it: a copied field reads as where it is declared.
    """
    by_name = {c.__name__: c for c in documented}
    out: dict[str, str] = {}
    for owner in owners:
        if owner is None:
            continue
        module = sys.modules.get(getattr(owner, "__module__", "") or "")
        for field, text in docstring_fields(owner).items():
            m = _AS_IN.match(text)
            if m:
                cls = by_name.get(m.group(1)) or getattr(module, m.group(1), None)
                own = docstring_fields(cls).get(m.group(2) or field) if cls else None
                text = own or text
            out[field] = text
    for cls in reversed(documented):
        for field, text in docstring_fields(cls).items():
            if not out.get(field):
                out[field] = text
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
    return text if len(text) <= 28 else text[:25] + "..."


def _fields(obj: Any) -> set[str]:
    return {f.name for f in dataclasses.fields(obj)} if dataclasses.is_dataclass(obj) else set()


def _static_rows(preset: presets.Preset, trainer: Any) -> list[dict[str, str]]:
    keys, _ = overrides.static_keys(preset, trainer)
    # the value the preset runs with: the preset's keyword default, the values its builder
    # declares (DQN homing: resolved; facing: the builder's defaults), the trainer's static field
    info = preset_info(trainer)
    static = program_parts(trainer).static
    built_defaults = info.static_defaults or {}
    params = inspect.signature(preset.fn).parameters
    helps = field_helps(
        [type(static), info.builder, preset.fn],
        _part_classes(trainer),
    )
    rows = []
    for key in sorted(keys):
        p = params.get(key)
        if p is not None and p.default is not inspect.Parameter.empty:
            default = p.default
        elif key in built_defaults:
            default = built_defaults[key]
        elif key in _fields(static):
            default = getattr(static, key)
        else:
            default = None
        rows.append(
            {
                "key": key,
                "kind": "static",
                "default": _short(default),
                "type": _type_name(default),
                "help": helps.get(key, ""),
            }
        )
        rows += _table_rows(key, trainer) if default is None else []
    return rows


_DERIVED = {"obs_shape", "num_actions", "obs_dtype"}  # a learner's, set from the task


def _table_rows(key: str, trainer: Any) -> list[dict[str, str]]:
    # a static table of the generic preset: the fields of the built part's static dataclass
    pp = program_parts(trainer)
    part = {"learner": pp.learner, "task": pp.task}.get(key)
    static = pp.static if key == "train" else getattr(part, "static", None)
    if not dataclasses.is_dataclass(static):
        return []
    helps = docstring_fields(type(static))
    return [
        {
            "key": f"{key}.{f}",
            "kind": "static",
            "default": _short(getattr(static, f)),
            "type": _type_name(getattr(static, f)),
            "help": helps.get(f, ""),
        }
        for f in sorted(_fields(static) - _DERIVED)
    ]


def _hyper_rows(hyper: Any, inert: dict[str, str]) -> list[dict[str, str]]:
    rows = []
    for key, leaf in hyper_leaves(hyper).items():
        *parents, last = key.split(".")
        node = hyper
        for part in parents:  # the object declaring the leaf holds its help
            node = node[part] if isinstance(node, dict) else getattr(node, part, None)
        help_ = docstring_fields(type(node)).get(last, "") if node is not None else ""
        if key in inert:  # refused as an override: say why first
            help_ = f"[inert: {inert[key].split(key, 1)[-1].strip()}] {help_}"
        rows.append(
            {
                "key": key,
                "kind": "traced",
                "default": _short(leaf),
                "type": _traced_type(leaf),
                "help": help_,
            }
        )
    return rows


def describe_preset(name: str) -> list[dict[str, str]]:
    """Rows ``{key, kind, default, type, help}`` for every static then traced key of ``name``.

    Traced defaults are the preset's own (its hyper overrides applied to the trainer's).

    Raises:
        KeyError: unknown preset; the message lists the known ones.
    """
    preset = presets.get_preset(name)
    trainer, preset_hyper = preset.build()
    hyper = overrides.apply_hyper(trainer.default_hyper(), preset_hyper)
    declared = program_parts(trainer).inert_hyper
    inert = declared(hyper) if callable(declared) else {}
    return _static_rows(preset, trainer) + _hyper_rows(hyper, inert)


def format_rows(rows: list[dict[str, str]], width: int | None = None, long: bool = False) -> str:
    """The rows as aligned text, grouped static then traced: ``key  type  value  help``, one
    line per key (help cut to the width); ``long`` wraps the whole help instead."""
    import shutil
    import textwrap

    width = width or max(100, shutil.get_terminal_size((100, 24)).columns)

    cols = ("key", "type", "default")
    w = {c: max([len(c), *(len(r[c]) for r in rows)]) for c in cols}
    indent = sum(w.values()) + 2 * len(cols)
    head = "  ".join(("value" if c == "default" else c).ljust(w[c]) for c in cols) + "  help"
    lines = []
    titles = {
        "static": "static keys (one compile per distinct value)",
        "traced": "traced keys (vmapped: any number of values, one compile)",
    }
    for kind, title in titles.items():
        group = [r for r in rows if r["kind"] == kind]
        if not group:
            continue
        lines += ["", title, head, "-" * min(width, len(head) + 20)]
        for r in group:
            left = "  ".join(r[c].ljust(w[c]) for c in cols) + "  "
            room = max(30, width - indent)
            if long:
                wrapped = textwrap.wrap(r["help"], room) or [""]
                lines.append(left + wrapped[0])
                lines += [" " * indent + more for more in wrapped[1:]]
            else:
                text = r["help"]
                lines.append(left + (text if len(text) <= room else text[: room - 3] + "..."))
    return "\n".join(lines[1:])


__all__ = ["describe_preset", "docstring_fields", "field_helps", "format_rows"]
