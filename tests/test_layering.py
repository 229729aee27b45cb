"""The layering of ``shared/ARCHITECTURE.md`` and the absence of import cycles, read from the code.

The import graph is built with ``ast`` from every module of ``pac_certify``, ``simulators`` and
``reports``. Every ``import`` statement counts, wherever it stands: at module level, inside a
function (a lazy import), under ``if TYPE_CHECKING:`` or in a ``try``. An edge goes from the
importing module to the most specific module it names: ``from pkg import name`` is an edge to
``pkg.name`` when that is a module, else to ``pkg``; ``import a.b`` is an edge to ``a.b``. The
parents that Python initialises on the way (``a`` for ``a.b``) are not edges: the importing code
did not choose them. Modules outside the three packages are ignored.

A *cycle* is a strongly connected component of this graph with more than one module (module A
reaches B and B reaches A through imports, lazy or not), or a module that imports itself.

Layering (``simulators`` and ``reports`` above the core, the CLI the one composition root):

- ``pac_certify`` outside ``pac_certify.cli`` imports neither ``simulators`` nor ``reports``;
- ``simulators`` and ``reports`` never import each other nor ``pac_certify.cli``;
- a task package ``simulators.<task>`` imports no other task package, and ``simulators`` itself
  (its ``__init__`` and ``base``) imports no task package (built-in tasks are lazy references);
- inside ``pac_certify`` no module imports a private name (``_x``) from another module.
"""

from __future__ import annotations

import ast
from collections.abc import Iterator
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("pac_certify", "simulators", "reports")


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(REPO).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _modules() -> dict[str, Path]:
    out = {}
    for package in PACKAGES:
        for path in sorted((REPO / package).rglob("*.py")):
            out[_module_name(path)] = path
    return out


MODULES = _modules()


def _is_package(name: str) -> bool:
    return MODULES[name].name == "__init__.py"


def _resolve_from(module: str, node: ast.ImportFrom) -> str:
    """The absolute module named by ``from <level dots><node.module> import ...`` in ``module``."""
    if node.level == 0:
        return node.module or ""
    package = module if _is_package(module) else module.rpartition(".")[0]
    parts = package.split(".")
    base = parts[: len(parts) - (node.level - 1)] if node.level > 1 else parts
    return ".".join([*base, node.module] if node.module else base)


def _internal(name: str) -> bool:
    return name.split(".")[0] in PACKAGES


def _imports(module: str) -> Iterator[tuple[str, int, list[str]]]:
    """(target module, line, imported names) for every import statement of ``module``."""
    tree = ast.parse(MODULES[module].read_text(encoding="utf-8"))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name, node.lineno, []
        elif isinstance(node, ast.ImportFrom):
            source = _resolve_from(module, node)
            plain = []
            for alias in node.names:
                sub = f"{source}.{alias.name}"
                if sub in MODULES:
                    yield sub, node.lineno, []
                else:
                    plain.append(alias.name)
            if plain:
                yield source, node.lineno, plain


def _graph() -> dict[str, dict[str, int]]:
    """module → {imported internal module: first line}."""
    graph: dict[str, dict[str, int]] = {}
    for module in MODULES:
        edges = graph.setdefault(module, {})
        for target, line, _ in _imports(module):
            if _internal(target):
                assert target in MODULES, f"{module}:{line} imports {target}, which does not exist"
                edges.setdefault(target, line)
    return graph


GRAPH = _graph()


def _strongly_connected(graph: dict[str, dict[str, int]]) -> list[list[str]]:
    """Tarjan's algorithm (iterative): the strongly connected components of ``graph``."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    components = []
    counter = 0
    for root in graph:
        if root in index:
            continue
        work = [(root, iter(graph[root]))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on_stack.add(root)
        while work:
            node, children = work[-1]
            advanced = False
            for child in children:
                if child not in index:
                    index[child] = low[child] = counter
                    counter += 1
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(graph[child])))
                    advanced = True
                    break
                if child in on_stack:
                    low[node] = min(low[node], index[child])
            if advanced:
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                component = []
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.append(member)
                    if member == node:
                        break
                components.append(sorted(component))
    return components


def _in(module: str, package: str) -> bool:
    return module == package or module.startswith(package + ".")


def _task_package(module: str) -> str | None:
    """``simulators.<task>`` for a module inside a task package (a sub-folder of simulators/);
    None for the shared modules beside them (``simulators.base``, ``simulators._pybullet``)."""
    parts = module.split(".")
    if parts[0] == "simulators" and len(parts) > 1 and (REPO / "simulators" / parts[1]).is_dir():
        return ".".join(parts[:2])
    return None


def test_the_graph_sees_lazy_imports_and_relative_ones():
    # a lazy import inside a function counts (the CLI renders through reports, lazily)
    assert "reports.rendering" in GRAPH["pac_certify.cli.report"]
    # relative imports resolve to the module they name
    assert "pac_certify.errors" in GRAPH["pac_certify.store"]
    assert "simulators.base" in GRAPH["simulators.toy.task"]
    # task packages are folders; the shared modules beside them are not
    assert _task_package("simulators.drone.render") == "simulators.drone"
    assert _task_package("simulators._pybullet") is None
    assert _task_package("simulators.base") is None


def test_the_cycle_finder_finds_cycles():
    graph = {"a": {"b": 1}, "b": {"c": 1}, "c": {"a": 1}, "d": {"a": 1}}
    assert sorted(c for c in _strongly_connected(graph) if len(c) > 1) == [["a", "b", "c"]]


def test_no_import_cycles():
    cycles = [c for c in _strongly_connected(GRAPH) if len(c) > 1]
    cycles += [[m] for m, edges in GRAPH.items() if m in edges]
    details = [
        " <-> ".join(c)
        + ": "
        + "; ".join(f"{a}:{GRAPH[a][b]} imports {b}" for a in c for b in c if b in GRAPH[a])
        for c in cycles
    ]
    assert not cycles, "import cycles:\n" + "\n".join(details)


def _violations(rule) -> list[str]:
    return [
        f"{module}:{line} imports {target}"
        for module, edges in GRAPH.items()
        for target, line in edges.items()
        if rule(module, target)
    ]


@pytest.mark.parametrize(
    ("description", "rule"),
    [
        (
            "the core imports neither simulators nor reports",
            lambda m, t: (
                _in(m, "pac_certify")
                and not _in(m, "pac_certify.cli")
                and (_in(t, "simulators") or _in(t, "reports"))
            ),
        ),
        (
            "simulators and reports do not import each other",
            lambda m, t: (
                (_in(m, "simulators") and _in(t, "reports"))
                or (_in(m, "reports") and _in(t, "simulators"))
            ),
        ),
        (
            "only the CLI is the composition root",
            lambda m, t: not _in(m, "pac_certify") and _in(t, "pac_certify.cli"),
        ),
        (
            "a task package imports no other task package",
            lambda m, t: (
                _in(m, "simulators")
                and _task_package(t) is not None
                and _task_package(t) != _task_package(m)
            ),
        ),
    ],
)
def test_layering(description, rule):
    assert not _violations(rule), description + ":\n" + "\n".join(_violations(rule))


def test_no_private_name_is_imported_across_core_modules():
    found = [
        f"{module}:{line} imports {name} from {target}"
        for module in MODULES
        if _in(module, "pac_certify")
        for target, line, names in _imports(module)
        if target != module
        for name in names
        if name.startswith("_") and not name.startswith("__")
    ]
    assert not found, "\n".join(found)


def test_moved_public_names_say_where_they_went():
    import importlib
    import sys

    sys.modules.pop("pac_certify.pipeline_gaussian", None)
    with pytest.warns(DeprecationWarning, match=r"pac_certify\.pipeline\.kinds\.gaussian"):
        shim = importlib.import_module("pac_certify.pipeline_gaussian")
    from pac_certify.pipeline.kinds.gaussian import SampledCell

    assert shim.SampledCell is SampledCell
    with pytest.raises(ImportError, match=r"simulators\.RegisteredTask"):
        from pac_certify.executors import RegisteredTask  # noqa: F401
    from pac_certify.pipeline import compute_costs, run_pipeline  # the old module's names

    assert callable(run_pipeline)
    assert callable(compute_costs)
