"""Named registries: tasks, learners and presets (one table each, for the CLI and the API).

A :class:`Registry` is a plain mapping from names to objects that

* refuses a duplicate name unless the caller passes ``replace=True``;
* lists the known names on a miss;
* holds the built-in entries as ``"module:attribute"`` strings, imported on first lookup, so
  ``import homing_jax`` stays light and no module of the package has to import this one back
  (no import cycles). Built-ins count as registered from the start: a user entry with a
  built-in's name is refused like any duplicate, whatever the import order.

All six kinds use this class: tasks and learners (here), presets (``launch/presets.py``),
observation modes (``tasks/homing.py``), rewards (``rewards/registry.py``) and networks
(``learners/networks.py``).
"""

from __future__ import annotations

import ast
import importlib
import importlib.util
import inspect
import sys
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import Any

from homing_jax.contract import check_learner, check_task


class Registry:
    """A registry of named objects (see the module docstring).

    Args:
        kind: what it holds, for messages (``"task"``, ``"preset"``, ...).
        builtins: name -> ``"module:attribute"`` of the built-in entries.
        descriptions: name -> one-line description, for built-ins whose docstring is not a
            literal in their module's source (e.g. one set on a generated function).
    """

    def __init__(
        self,
        kind: str,
        builtins: Mapping[str, str] | None = None,
        descriptions: Mapping[str, str] | None = None,
    ):
        self.kind = kind
        self._items: dict[str, Any] = dict(builtins or {})
        self._descriptions: dict[str, str] = dict(descriptions or {})

    def register(
        self, name: str, obj: Any = None, *, replace: bool = False, description: str = ""
    ) -> Any:
        """Register ``obj`` as ``name``; without ``obj``, return a decorator.

        Raises:
            ValueError: ``name`` is taken (a built-in or an earlier entry) and ``replace`` is
                False; or ``name`` is not a non-empty string.
        """
        if not isinstance(name, str) or not name:
            raise ValueError(f"a {self.kind} name must be a non-empty string, got {name!r}")

        def deco(o: Any) -> Any:
            if name in self._items and not replace:
                raise ValueError(
                    f"{self.kind} '{name}' is already registered; pass replace=True to replace it"
                )
            self._items[name] = o
            if isinstance(o, str) and ":" in o:  # "module:attribute", imported on first use
                self._descriptions.pop(name, None)
                if description:
                    self._descriptions[name] = description
                return o
            doc = description or (inspect.getdoc(o) or "").split("\n")[0]
            self._descriptions[name] = doc
            return o

        return deco if obj is None else deco(obj)

    def get(self, name: str) -> Any:
        """The entry called ``name`` (a built-in is imported on first use).

        Raises:
            KeyError: unknown name; the message lists the known ones.
        """
        try:
            item = self._items[name]
        except KeyError:
            known = ", ".join(sorted(self._items)) or "(none registered)"
            raise KeyError(f"unknown {self.kind} '{name}'; known: {known}") from None
        if isinstance(item, str) and ":" in item:
            mod, attr = item.split(":", 1)
            item = getattr(importlib.import_module(mod), attr)
            self._items[name] = item
        return item

    def describe_one(self, name: str) -> str:
        """The one-line description of ``name`` (its docstring's first line by default)."""
        item = self.get(name)
        return self._descriptions.get(name) or (inspect.getdoc(item) or "").split("\n")[0]

    def describe(self, load: bool = True) -> dict[str, str]:
        """Every name mapped to its one-line description.

        Args:
            load: import the built-ins to read their docstrings; False reads a not yet imported
                built-in's docstring from its module's source instead (nothing is imported:
                what ``homing-jax list`` prints without starting JAX).
        """
        if load:
            return {name: self.describe_one(name) for name in sorted(self._items)}
        return {name: self._describe_unloaded(name) for name in sorted(self._items)}

    def _describe_unloaded(self, name: str) -> str:
        item = self._items[name]
        if self._descriptions.get(name):
            return self._descriptions[name]
        if not (isinstance(item, str) and ":" in item):
            return self.describe_one(name)
        mod, attr = item.split(":", 1)
        if mod in sys.modules:  # imported already: nothing to save
            return self.describe_one(name)
        doc = source_docstring(mod, attr)
        return self.describe_one(name) if doc is None else doc.split("\n")[0]

    def pop(self, name: str, default: Any = None) -> Any:
        """Remove ``name`` (a user entry being withdrawn, e.g. by a test); return it."""
        self._descriptions.pop(name, None)
        return self._items.pop(name, default)

    def names(self) -> list[str]:
        """Registered names, sorted (imports nothing)."""
        return sorted(self._items)

    def __contains__(self, name: object) -> bool:
        return name in self._items

    def __iter__(self) -> Iterator[str]:
        return iter(self.names())


def module_source(module: str) -> Path | None:
    """The source file of a module, found without importing it (None for one that does not
    exist, or a submodule of another package, whose parents a lookup would import)."""
    root, _, rest = module.partition(".")
    if root != __name__.split(".")[0]:
        if rest:
            return None
        spec = importlib.util.find_spec(module)  # a top-level module: nothing is imported
        origin = spec.origin if spec is not None else None
        return Path(origin) if origin and origin.endswith(".py") else None
    base = Path(__file__).resolve().parent.joinpath(*rest.split(".")) if rest else None
    for path in (base.with_suffix(".py"), base / "__init__.py") if base else ():
        if path.is_file():
            return path
    return None


def source_docstring(module: str, attr: str) -> str | None:
    """The docstring of the function or class ``attr`` as written in ``module``'s source, read
    without importing the module (None where the source holds no literal docstring for it)."""
    path = module_source(module)
    if path is None:
        return None
    for node in ast.parse(path.read_text()).body:
        defs = (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)
        if isinstance(node, defs) and node.name == attr:
            return ast.get_docstring(node)
    return None


def registered_in_source(module: str, callees: tuple[str, ...]) -> list[str]:
    """Names that ``module``'s source registers by calling one of ``callees`` with a string
    literal first (``register_reward("simple", ...)``, ``_NETWORKS.register("mlp", ...)``),
    read without importing it; sorted."""
    path = module_source(module)
    if path is None:
        return []
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if not isinstance(node, ast.Call) or not node.args:
            continue
        f = node.func
        callee = f.id if isinstance(f, ast.Name) else ast.unparse(f)
        first = node.args[0]
        if callee in callees and isinstance(first, ast.Constant) and isinstance(first.value, str):
            out.add(first.value)
    return sorted(out)


TASKS = Registry(
    "task",
    {
        "homing": "homing_jax.tasks.homing:make_homing",
        "facing": "homing_jax.tasks.facing:make_facing",
        "facing_table": "homing_jax.experiments.facing.table:make_facing_table",
    },
)
"""Task factories: ``factory(scene=None, **static) -> env`` (env protocol, ``tasks/core.py``)."""

LEARNERS = Registry(
    "learner",
    {
        "dqn": "homing_jax.learners.dqn:build_dqn",
        "dsom_q": "homing_jax.learners.dsom_q:build_dsom_q",
    },
)
"""Learner builders: ``build(obs_spec, num_actions, **static) -> learner`` (learners/base.py)."""


DATASETS = Registry(
    "dataset",
    {"facing_samples": "homing_jax.experiments.facing.slots:facing_samples"},
)
"""Fixed data-set factories: ``factory(task, **static) -> FixedData`` (``engine/trainer_types``):
the transition sets of the generic preset's ``data`` table (``data.name`` picks one)."""

EVALUATORS = Registry(
    "evaluator",
    {"facing_paper": "homing_jax.experiments.facing.slots:paper_test"},
)
"""Evaluator factories: ``factory(task, **static) -> evaluator`` (an object with ``evaluate``,
``contract.check_evaluator``): the generic preset's ``eval`` table (``eval.name`` picks one)."""


def register_task(name: str, factory: Callable | None = None, *, replace: bool = False) -> Any:
    """Register a task factory ``factory(scene=None, **static) -> env``; usable as a decorator.

    The env follows the protocol of ``homing_jax.tasks.core`` (``reset``, ``step``,
    ``num_actions``, ``obs_spec``, ``default_hyper``; ``evaluator(n)`` or ``evaluate`` for tests).
    """
    return TASKS.register(name, factory, replace=replace)


def register_learner(name: str, build: Callable | None = None, *, replace: bool = False) -> Any:
    """Register a learner builder ``build(obs_spec, num_actions, **static) -> learner``."""
    return LEARNERS.register(name, build, replace=replace)


def register_dataset(name: str, factory: Callable | None = None, *, replace: bool = False) -> Any:
    """Register a data-set factory ``factory(task, **static) -> FixedData``; usable as a
    decorator. The generic preset's ``data = {name = ..., ...}`` table builds it."""
    return DATASETS.register(name, factory, replace=replace)


def register_evaluator(name: str, factory: Callable | None = None, *, replace: bool = False) -> Any:
    """Register an evaluator factory ``factory(task, **static) -> evaluator``; usable as a
    decorator. The generic preset's ``eval = {name = ..., ...}`` table builds it."""
    return EVALUATORS.register(name, factory, replace=replace)


def make_task(name: str, scene: str | None = None, **static: Any) -> Any:
    """Build the task ``name`` (its default scene when ``scene`` is None), checked against the
    task contract (``homing_jax/contract.py``).

    Raises:
        KeyError: unknown name. ContractError: the built task lacks a member it needs.
    """
    factory = TASKS.get(name)
    task = factory(**static) if scene is None else factory(scene, **static)
    check_task(task)
    return task


def make_learner(name: str, obs_spec: Any, num_actions: int, **static: Any) -> Any:
    """Build the learner ``name`` for an observation spec and an action count, checked against
    the learner contract (``homing_jax/contract.py``).

    Raises:
        KeyError: unknown name. ContractError: the built learner lacks a member it needs.
    """
    learner = LEARNERS.get(name)(obs_spec, num_actions, **static)
    check_learner(learner)
    return learner
