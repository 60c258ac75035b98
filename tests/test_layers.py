"""Package layering: imports point one way, no cycles (lazy imports included), small modules.

Every ``import`` / ``from ... import`` of a ``homing_jax`` module is read from the source with
``ast`` -- at module level and inside functions alike, so a cycle hidden behind a lazy import
counts -- and checked against the dependency direction of ``docs/architecture.md``:
``sim <- sensors <- tasks <- engine <- launch``; rewards and learners depend on nothing in tasks; io
(results, plots, images) knows no sensors, tasks, training or learners. Nothing here imports the
package, so the test is instant.
"""

import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "homing_jax"
MAX_LINES = 400
# Modules allowed over the limit (none: the design's "a module under ~400 lines").
OVER_LIMIT_ALLOWED: set[str] = set()  # every module is within the limit
# Import edges that close a cycle today, each a lazy import in a file being split by other work;
# the cycle test ignores exactly these edges (remove an entry once its cycle is gone).
KNOWN_CYCLE_EDGES: set[tuple[str, str]] = set()
# layer -> layers it must not import (``homing_jax.<layer>`` and everything under it)
UPPER = ("engine", "launch", "experiments")
FORBIDDEN = {
    "sim": ("sensors", "tasks", *UPPER),
    "sensors": ("tasks", "learners", *UPPER),
    "tasks": ("learners", *UPPER),
    "learners": ("tasks", "sensors", *UPPER),
    "rewards": ("tasks", "sensors", *UPPER),
    "io": ("sensors", "tasks", "learners", *UPPER),
    # the engine runs any task x learner: it knows no spec, preset, run directory or experiment
    "engine": ("launch", "experiments"),
}


def _module_name(path: Path) -> str:
    parts = path.relative_to(PKG.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {_module_name(p): p for p in sorted(PKG.rglob("*.py"))}


def _resolve(name: str) -> str | None:
    """The module an imported dotted name belongs to: itself, else its longest known parent."""
    while name:
        if name in MODULES:
            return name
        name = name.rpartition(".")[0]
    return None


def _imports(mod: str) -> set[str]:
    """``homing_jax`` modules that ``mod`` imports anywhere in its source (any depth)."""
    path = MODULES[mod]
    package = mod if path.name == "__init__.py" else mod.rpartition(".")[0]
    out = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:  # relative: from the package, up level - 1
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*anchor, base] if base else anchor)
            # ``from pkg import sub`` depends on the submodule when there is one, else on pkg
            names = [
                f"{base}.{a.name}" if f"{base}.{a.name}" in MODULES else base for a in node.names
            ]
        else:
            continue
        for name in names:
            if name == "homing_jax" or name.startswith("homing_jax."):
                target = _resolve(name)
                if target is not None and target != mod:
                    out.add(target)
    return out


GRAPH = {mod: _imports(mod) for mod in MODULES}


def _layer(mod: str) -> str | None:
    parts = mod.split(".")
    return parts[1] if len(parts) > 1 else None


def test_the_graph_sees_lazy_imports():
    # cli imports (almost) everything inside its command functions: the walk must find them
    assert "homing_jax.launch.sweep" in GRAPH["homing_jax.cli"]
    assert any(_layer(m) == "sim" for m in GRAPH["homing_jax.sensors.camera"])


@pytest.mark.parametrize("layer", sorted(FORBIDDEN))
def test_dependency_direction(layer):
    bad = [
        f"{mod} imports {dep}"
        for mod, deps in sorted(GRAPH.items())
        if _layer(mod) == layer
        for dep in sorted(deps)
        if _layer(dep) in FORBIDDEN[layer]
    ]
    assert not bad, "\n".join(bad)


def _find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle of ``graph`` as a path ``[a, b, ..., a]``, or ``None`` (iterative DFS)."""
    state = dict.fromkeys(graph, 0)  # 0 new, 1 on the stack, 2 done
    for root in sorted(graph):
        if state[root]:
            continue
        stack = [(root, iter(sorted(graph[root])))]
        state[root] = 1
        while stack:
            node, it = stack[-1]
            nxt = next(it, None)
            if nxt is None:
                state[node] = 2
                stack.pop()
            elif state[nxt] == 1:
                path = [n for n, _ in stack]
                return [*path[path.index(nxt) :], nxt]
            elif state[nxt] == 0:
                state[nxt] = 1
                stack.append((nxt, iter(sorted(graph[nxt]))))
    return None


def test_find_cycle_finds_one():
    assert _find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _find_cycle({"a": {"b"}, "b": set()}) is None


def test_no_import_cycles():
    graph = {m: {d for d in deps if (m, d) not in KNOWN_CYCLE_EDGES} for m, deps in GRAPH.items()}
    cycle = _find_cycle(graph)
    assert cycle is None, "import cycle: " + " -> ".join(cycle)


def test_modules_are_small():
    long = {}
    for path in MODULES.values():
        rel = path.relative_to(PKG.parent).as_posix()
        n = len(path.read_text().splitlines())
        if n > MAX_LINES and rel not in OVER_LIMIT_ALLOWED:
            long[rel] = n
    assert not long, f"modules over {MAX_LINES} lines: {long}"
