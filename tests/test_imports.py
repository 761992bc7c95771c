"""The packages' import structure: no import cycle, no import from a layer to a higher one (the layer table of
``docs/architecture.md``), ``kit/`` imports nothing above itself, the baselines use only the public API, any import
order works.

The graph is static (parsed with :mod:`ast`, nothing imported): a node per module of ``bimanual_bench`` and
``baselines``, an edge for every import of a package module anywhere in a module's body (module level and inside
functions alike: a function-local import that dodges a cycle is still a cycle), except under ``if TYPE_CHECKING:``,
which never runs. ``from X import name`` is an edge to the module ``X.name`` when that is a module, else to ``X``.
Importing ``a.b.c`` also runs the packages ``a`` and ``a.b``: an edge to each of them too, except to the importing
module's own packages (Python initialises a package before its modules, so a package's ``__init__`` importing its
own modules is not a cycle).
"""

from __future__ import annotations

import ast
import fnmatch
import functools
import json
import os
import random
import re
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("bimanual_bench", "baselines")

KIT = "bimanual_bench.kit"
KIT_MAY_IMPORT = (
    "bimanual_bench.vocab",
    "bimanual_bench.errors",
    "bimanual_bench.recording",
    "bimanual_bench.relation_bits",
    "bimanual_bench.atomic",
    "bimanual_bench.jsonread",
)
"""The low-level modules of ``bimanual_bench`` that ``kit/`` builds on (besides itself): the vocabulary, the errors,
atomic file writes (the downloader's state file), the bounded regular-file reader (``metadata.csv``, the state file),
the in-memory :class:`~bimanual_bench.recording.Recording` it reads into, and the spatial relations' packed and JSON
forms (what a ``spatial_relations`` file encodes; :mod:`bimanual_bench.relation_bits`, not the relation engine of
``perception/``, which reads kit). They import nothing of the package but each other, so ``kit/`` stays a format
library that the dataset layer (``data``: the cache, ``bimanual-bench prepare``) is built on."""


def module_files() -> dict[str, Path]:
    """Every module of the packages by dotted name (a package by its ``__init__``)."""
    out = {}
    for package in PACKAGES:
        for path in sorted((REPO / package).rglob("*.py")):
            parts = path.relative_to(REPO).with_suffix("").parts
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = path
    return out


def _is_type_checking(node: ast.If) -> bool:
    test = node.test
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _imports(tree: ast.AST):
    """Import nodes of a module, anywhere in it, except under ``if TYPE_CHECKING:``."""
    stack = [tree]
    while stack:
        node = stack.pop()
        if isinstance(node, ast.If) and _is_type_checking(node):
            stack.extend(node.orelse)
            continue
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            yield node
        stack.extend(ast.iter_child_nodes(node))


@functools.cache
def import_graph() -> dict[str, dict[str, int]]:
    """``module -> {imported package module: line of the first such import}``."""
    files = module_files()
    graph: dict[str, dict[str, int]] = {}
    for name, path in files.items():
        is_package = path.name == "__init__.py"
        edges: dict[str, int] = {}

        def add(target: str, line: int) -> None:
            if target not in files or target == name:  # noqa: B023 (used at once)
                return
            edges.setdefault(target, line)  # noqa: B023
            parts = target.split(".")
            for i in range(1, len(parts)):  # importing a.b.c runs a and a.b first, unless they hold this module
                package = ".".join(parts[:i])
                if not (name == package or name.startswith(package + ".")):  # noqa: B023
                    edges.setdefault(package, line)  # noqa: B023

        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        for node in sorted(_imports(tree), key=lambda n: n.lineno):
            if isinstance(node, ast.Import):
                for alias in node.names:
                    add(alias.name, node.lineno)
                continue
            if node.level:
                base = name.split(".") if is_package else name.split(".")[:-1]
                base = base[: len(base) - (node.level - 1)]
                module = ".".join([*base, *([node.module] if node.module else [])])
            else:
                module = node.module or ""
            for alias in node.names:
                sub = f"{module}.{alias.name}"
                add(sub if sub in files else module, node.lineno)
        graph[name] = edges
    return graph


def import_cycles(graph: dict[str, dict[str, int]]) -> list[tuple[list[str], list[str]]]:
    """``(modules, cycle)`` per strongly connected component of more than one module (Tarjan): its sorted modules
    and one shortest cycle ``[a, b, ..., a]`` through the first of them."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    on_stack: set[str] = set()
    stack: list[str] = []
    components: list[list[str]] = []

    def connect(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph[v]:
            if w not in index:
                connect(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                components.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            connect(v)

    cycles = []
    for component in components:  # a shortest cycle through the component's first module, by breadth-first search
        members = set(component)
        start = component[0]
        parent: dict[str, str] = {}
        frontier = [start]
        found = None
        while frontier and found is None:
            nxt = []
            for v in frontier:
                for w in sorted(graph[v]):
                    if w not in members:
                        continue
                    if w == start:
                        found = v
                        break
                    if w not in parent:
                        parent[w] = v
                        nxt.append(w)
                if found is not None:
                    break
            frontier = nxt
        path = [found]
        while path[-1] != start:
            path.append(parent[path[-1]])
        cycles.append((component, [*reversed(path), start]))
    return cycles


def _describe(component: list[str], cycle: list[str], graph: dict[str, dict[str, int]]) -> str:
    path = " -> ".join(f"{a} (line {graph[a][b]})" for a, b in zip(cycle, cycle[1:])) + f" -> {cycle[-1]}"
    return f"{path}\n  (modules in this cycle: {', '.join(component)})"


def test_no_import_cycle():
    graph = import_graph()
    assert len(graph) > 50, "the module walk found too few modules"
    cycles = import_cycles(graph)
    assert not cycles, "import cycles:\n" + "\n".join(_describe(*c, graph) for c in cycles)


def test_import_cycles_names_a_cycle():
    graph = {"a": {"b": 1}, "b": {"c": 2, "e": 5}, "c": {"a": 3, "d": 4}, "d": {}, "e": {"b": 6}}
    assert import_cycles(graph) == [(["a", "b", "c", "e"], ["a", "b", "c", "a"])]
    assert import_cycles({"a": {"b": 1}, "b": {}}) == []


def test_kit_imports_nothing_above_itself():
    bad = []
    for name, edges in import_graph().items():
        if name != KIT and not name.startswith(KIT + "."):
            continue
        for target, line in edges.items():
            inside = target == KIT or target.startswith(KIT + ".")
            if not inside and target.startswith("bimanual_bench") and target not in KIT_MAY_IMPORT:
                bad.append(f"{name} (line {line}) imports {target}")
    assert not bad, f"kit/ may import only itself and {KIT_MAY_IMPORT}:\n" + "\n".join(bad)


def test_low_level_modules_import_only_each_other():
    graph = import_graph()
    for name in KIT_MAY_IMPORT:
        assert set(graph[name]) <= set(KIT_MAY_IMPORT), f"{name} imports {sorted(set(graph[name]))}"


def test_the_registry_is_low_level():
    """Every layer reads :mod:`bimanual_bench.registry`, so it imports nothing of the package but the errors."""
    assert set(import_graph()["bimanual_bench.registry"]) <= {"bimanual_bench.errors", "bimanual_bench.vocab"}


ARCHITECTURE = REPO / "docs" / "architecture.md"
_LAYER_ROW = re.compile(r"^\|\s*(\d+) ([^|]+?)\s*\|([^|]*)\|\s*([^|]*?)\s*\|\s*$")


def layer_table(text: str) -> list[tuple[int, str, tuple[str, ...], str]]:
    """``(number, name, module patterns, may import)`` per row of the doc's layer table, in order."""
    rows = []
    for line in text.splitlines():
        m = _LAYER_ROW.match(line)
        if m:
            rows.append((int(m[1]), m[2], tuple(re.findall(r"`([^`]+)`", m[3])), m[4]))
    return rows


def _matches(module: str, pattern: str) -> bool:
    """Whether a dotted module name is the pattern's module or package (or a glob of it); names outside
    ``baselines`` are relative to ``bimanual_bench`` (``bimanual_bench`` itself: the root package)."""
    rel = module if module == "bimanual_bench" or module.startswith("baselines") else module[len("bimanual_bench.") :]
    if "*" in pattern:
        return fnmatch.fnmatchcase(rel, pattern)
    return rel == pattern or rel.startswith(pattern + ".")


def module_layers(rows) -> tuple[dict[str, int], list[str]]:
    """Every module's layer number (glob rows, the commands, win over plain ones), and the problems: a module in no
    row, or in two plain rows."""
    layers, problems = {}, []
    for name in module_files():
        globbed = [n for n, _, pats, _ in rows if any("*" in p and _matches(name, p) for p in pats)]
        plain = [n for n, _, pats, _ in rows if any("*" not in p and _matches(name, p) for p in pats)]
        found = globbed or plain
        if len(set(found)) != 1:
            problems.append(f"{name}: in {'no layer' if not found else f'layers {sorted(set(found))}'}")
            continue
        layers[name] = found[0]
    return layers, problems


def test_the_architecture_doc_places_every_module_in_one_layer():
    rows = layer_table(ARCHITECTURE.read_text(encoding="utf-8"))
    assert [n for n, *_ in rows] == list(range(len(rows))) and len(rows) >= 8, "the layer table's rows: 0, 1, ..."
    for n, name, _, may in rows:
        expected = "0" if n == 0 else f"0–{n}"
        assert may == expected, (
            f"layer {n} {name}: 'may import' says {may!r}; a layer imports its own and lower: {expected}"
        )
    _, problems = module_layers(rows)
    assert not problems, "docs/architecture.md's layer table does not place:\n" + "\n".join(problems)


def upward_imports(graph: dict[str, dict[str, int]], layers: dict[str, int]) -> list[str]:
    """Every import of a module from a higher layer than its own, ``module (line N, layer a) imports target (layer
    b)``; imports of the root package ``bimanual_bench`` (which runs before any of its modules) are allowed."""
    bad = []
    for module, edges in graph.items():
        for target, line in edges.items():
            if target != "bimanual_bench" and layers[target] > layers[module]:
                bad.append(f"{module} (line {line}, layer {layers[module]}) imports {target} (layer {layers[target]})")
    return bad


def test_no_import_goes_up_a_layer():
    layers, problems = module_layers(layer_table(ARCHITECTURE.read_text(encoding="utf-8")))
    assert not problems
    bad = upward_imports(import_graph(), layers)
    assert not bad, "imports from a lower layer to a higher one (docs/architecture.md):\n" + "\n".join(bad)


def test_the_layer_check_finds_an_upward_import():
    rows = [(0, "low", ("vocab",), "0"), (1, "high", ("graphs", "*.cli"), "0–1")]
    assert layer_table("| 0 low | `vocab` | 0 |\n| 1 high | `graphs`, `*.cli` | 0–1 |") == rows
    assert _matches("bimanual_bench.graphs.batch", "graphs") and not _matches("bimanual_bench.graphs_x", "graphs")
    assert _matches("bimanual_bench.kit.cli", "*.cli") and not _matches("bimanual_bench.kit.clix", "*.cli")
    layers = {"v": 0, "g": 1, "bimanual_bench": 1}
    graph = {"v": {"g": 7, "bimanual_bench": 3}, "g": {"v": 2}, "bimanual_bench": {}}
    assert upward_imports(graph, layers) == ["v (line 7, layer 0) imports g (layer 1)"]


def test_baselines_use_only_the_public_api():
    """No baselines module imports a name or module of ``bimanual_bench`` that starts with ``_``."""
    bad = []
    for name, path in module_files().items():
        if not name.startswith("baselines"):
            continue
        for node in _imports(ast.parse(path.read_text(encoding="utf-8"))):
            if (
                isinstance(node, ast.ImportFrom)
                and node.level == 0
                and (node.module or "").startswith("bimanual_bench")
            ):
                private = [a.name for a in node.names if a.name.startswith("_")]
                private += [p for p in node.module.split(".") if p.startswith("_") and p != "__main__"]
            elif isinstance(node, ast.Import):
                private = [
                    a.name
                    for a in node.names
                    if a.name.startswith("bimanual_bench") and any(p.startswith("_") for p in a.name.split("."))
                ]
            else:
                continue
            bad += [f"{name} (line {node.lineno}): {p}" for p in private]
    assert not bad, "baselines import private parts of bimanual_bench:\n" + "\n".join(bad)


PRELOADED = ("numpy", "torch", "scipy.signal", "scipy.stats", "gymnasium", "tqdm")
"""Third-party libraries imported once before the orders fork off: most of the import time, and no part of the
package's import order (no module of ours is loaded when they are)."""

_IMPORT_ORDER = """
def import_in_order(label, order):
    done = []
    try:
        for name in order:
            done.append(name)
            importlib.import_module(name)
    except BaseException:
        print(f"{label} order: importing {done[-1]} after {done[:-1]} failed:", file=sys.stderr)
        traceback.print_exc()
        sys.stderr.flush()
        return 1
    return 0
"""

_FORKED_ORDERS = """
for lib in PRELOADED:
    try:
        importlib.import_module(lib)
    except ImportError:
        pass
ours = [m for m in sys.modules if m.split(".")[0] in ("bimanual_bench", "baselines")]
assert not ours, f"preloading imported {ours}"
failed = 0
for label, order in json.loads(sys.stdin.read()).items():
    pid = os.fork()
    if pid == 0:
        os._exit(import_in_order(label, order))
    failed += os.waitpid(pid, 0)[1] != 0
sys.exit(1 if failed else 0)
"""

_ONE_ORDER = """
(label, order), = json.loads(sys.stdin.read()).items()
sys.exit(import_in_order(label, order))
"""


def test_every_import_order_works():
    """Every module imports in a fresh process whatever was imported before it: sorted, reversed and three random
    orders, one process each, forked from one that has imported only :data:`PRELOADED` (without ``os.fork``: one
    interpreter per order). ``__main__`` modules, which run their command, are left out."""
    names = sorted(n for n in module_files() if not n.endswith(".__main__"))
    rng = random.Random(17)
    orders = {"sorted": names, "reversed": names[::-1]}
    orders.update({f"random #{i}": rng.sample(names, len(names)) for i in (1, 2, 3)})
    head = f"import importlib, json, os, sys, traceback\nPRELOADED = {PRELOADED!r}\n{_IMPORT_ORDER}"
    if hasattr(os, "fork"):
        jobs = [(head + _FORKED_ORDERS, orders)]
    else:
        jobs = [(head + _ONE_ORDER, {label: order}) for label, order in orders.items()]
    for script, given in jobs:
        run = subprocess.run(
            [sys.executable, "-c", script], input=json.dumps(given), cwd=REPO, capture_output=True, text=True
        )
        assert run.returncode == 0, run.stderr[-6000:]
