"""The package's shape: its subpackages are layers, imports only go down, there are no import
cycles, nothing reads another module's private arrays, and every module says what it is for.

``LAYERS`` is the one statement of the layering; ``docs/architecture.md`` repeats it in prose
(the last test keeps the two in step). The modules are read as text with ``ast``, never imported,
so the test sees every import as written, including those inside functions (the optional
dependencies, imported where they are used).

What an import names is what counts: ``from ..results import StudyResult`` in
``vpcro.study.report.figures`` is an edge to ``vpcro.study.results``, not to the ``vpcro.study``
package whose ``__init__`` Python runs first. (Every module would otherwise depend on
``vpcro/__init__``, the public API at the top.)
"""

from __future__ import annotations

import ast
import fnmatch
import graphlib
from dataclasses import dataclass
from functools import cache
from pathlib import Path

from repo import ROOT

SRC = ROOT / "src"
PACKAGE = "vpcro"

#: The layers, lowest first. A module may import modules of its own layer (without a cycle) or
#: of a lower one, never of a higher one. A module's layer is its most specific entry: its own
#: name, else the longest pattern it matches (``*`` as in ``fnmatch``). A package's ``__init__``
#: is named on its own where it re-exports from a layer above its modules' (``vpcro.study``
#: gathers the run and the output).
LAYERS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("base", ("vpcro._*",)),
    ("core", ("vpcro.core", "vpcro.core.*")),
    # A batch's result text and the processes that answer a big one are not the core's
    # (CORE_FORBIDDEN): they sit on it, with the other formats.
    ("formats, obd", ("vpcro.formats", "vpcro.formats.*", "vpcro.formats.batch_output",
                      "vpcro.formats.batch_workers", "vpcro.obd", "vpcro.obd.*")),
    ("study", ("vpcro.study.*",)),
    ("study.report", ("vpcro.study.report", "vpcro.study.report.*")),
    # The pairs dataset writes files, as the folder does.
    ("study.output", ("vpcro.study.output", "vpcro.study.dataset", "vpcro.study")),
    ("service", ("vpcro.service", "vpcro.service.*")),
    ("cli", ("vpcro.cli", "vpcro.cli.*")),
    ("api", ("vpcro", "vpcro.__main__")),
)

#: What the routing core (``vpcro.core.*``) never imports: it starts no processes and writes no
#: output format (``formats.batch_output`` writes a batch's text, ``formats.batch_workers``
#: answers it on worker processes); it may read its inputs (``_io.read_csv``).
CORE_FORBIDDEN = ("csv", "multiprocessing", "concurrent.futures", "subprocess",
                  "vpcro._processes")
CORE_FORBIDDEN_NAMES = {"vpcro._io": ("atomic_write_text", "atomic_write_bytes", "write_folder")}

#: The CSR arrays a search runs on are the network's business; everything else uses its
#: public attributes.
PRIVATE_NETWORK_ATTRIBUTES = ("_csr32",)
NETWORK_MODULE = "vpcro.core.network"


@dataclass(frozen=True)
class Import:
    importer: str
    imported: str  # a module name as written, resolved; may name no module of the package
    line: int
    deferred: bool  # inside a function: runs when called, not when the importer is imported


@dataclass(frozen=True)
class Module:
    name: str
    path: Path
    tree: ast.Module


@cache
def modules() -> dict[str, Module]:
    """Every module of the package by dotted name (a package by its own name)."""
    out = {}
    for path in sorted((SRC / PACKAGE).rglob("*.py")):
        parts = list(path.relative_to(SRC).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        name = ".".join(parts)
        out[name] = Module(name, path, ast.parse(path.read_text(encoding="utf-8"), str(path)))
    return out


def _imports_of(module: Module, known: dict[str, Module]) -> list[Import]:
    package = module.name if module.path.name == "__init__.py" else module.name.rpartition(".")[0]
    found: list[Import] = []

    def visit(node: ast.AST, deferred: bool) -> None:
        if isinstance(node, ast.Import):
            for alias in node.names:
                found.append(Import(module.name, alias.name, node.lineno, deferred))
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[:len(package.split(".")) - (node.level - 1)]
                source = ".".join(base + ([node.module] if node.module else []))
            else:
                source = node.module or ""
            for alias in node.names:
                sub = f"{source}.{alias.name}"
                found.append(Import(module.name, sub if sub in known else source, node.lineno,
                                    deferred))
        inside = deferred or isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef,
                                               ast.Lambda))
        for child in ast.iter_child_nodes(node):
            visit(child, inside)

    visit(module.tree, False)
    return [i for i in found if i.imported.split(".")[0] == PACKAGE]


@cache
def imports() -> tuple[Import, ...]:
    """Every import of a module of the package by a module of the package."""
    known = modules()
    return tuple(i for m in known.values() for i in _imports_of(m, known))


def layer_of(name: str) -> int | None:
    """The index in ``LAYERS`` of a module's layer, or None if no entry covers it."""
    best: tuple[int, int, int] | None = None  # (exact, pattern length, layer)
    for index, (_, patterns) in enumerate(LAYERS):
        for pattern in patterns:
            if pattern == name:
                rank = (1, len(pattern), index)
            elif "*" in pattern and fnmatch.fnmatchcase(name, pattern):
                rank = (0, len(pattern), index)
            else:
                continue
            if best is None or rank > best:
                best = rank
    return None if best is None else best[2]


def _where(i: Import) -> str:
    return f"{modules()[i.importer].path.relative_to(ROOT)}:{i.line}"


def test_every_module_has_one_layer_and_every_entry_a_module():
    names = list(modules())
    assert len(names) > 20, f"found only {names} under {SRC / PACKAGE}"
    unplaced = [n for n in names if layer_of(n) is None]
    assert not unplaced, f"modules in no layer of LAYERS (add them): {unplaced}"
    unused = [p for _, patterns in LAYERS for p in patterns
              if not any(p == n or fnmatch.fnmatchcase(n, p) for n in names)]
    assert not unused, f"LAYERS entries that match no module (remove them): {unused}"


def test_imports_name_modules_that_exist():
    known = modules()
    stale = [f"{_where(i)} imports {i.imported}" for i in imports() if i.imported not in known]
    assert not stale, "imports of modules the package does not have:\n" + "\n".join(stale)


def test_no_module_imports_a_higher_layer():
    upward = []
    for i in imports():
        if i.imported not in modules():
            continue  # the test above names it
        low, high = layer_of(i.importer), layer_of(i.imported)
        if low is not None and high is not None and high > low:
            upward.append(f"{_where(i)}: {i.importer} ({LAYERS[low][0]}) imports "
                          f"{i.imported} ({LAYERS[high][0]})"
                          + (" inside a function" if i.deferred else ""))
    assert not upward, "imports from a higher layer:\n" + "\n".join(upward)


def test_no_import_cycles():
    # Deferred imports count too: an import moved into a function to dodge a cycle still leaves
    # the two modules needing each other.
    graph: dict[str, set[str]] = {name: set() for name in modules()}
    for i in imports():
        if i.imported in graph and i.imported != i.importer:
            graph[i.importer].add(i.imported)
    try:
        tuple(graphlib.TopologicalSorter(graph).static_order())
    except graphlib.CycleError as exc:
        cycle = exc.args[1]  # [a, b, ..., a], each imported by the next
        steps = []
        for imported, importer in zip(cycle, cycle[1:]):
            i = next(i for i in imports() if i.importer == importer and i.imported == imported)
            steps.append(f"{_where(i)}: {importer} imports {imported}"
                         + (" (inside a function)" if i.deferred else ""))
        raise AssertionError("import cycle:\n" + "\n".join(steps)) from None


def test_the_routing_core_starts_no_process_and_writes_no_output_format():
    found = []
    for name, module in modules().items():
        if layer_of(name) != layer_of("vpcro.core"):
            continue
        for i in _imports_of(module, modules()):
            if any(i.imported == f or i.imported.startswith(f + ".") for f in CORE_FORBIDDEN):
                found.append(f"{_where(i)} imports {i.imported}")
        for node in ast.walk(module.tree):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and not node.level:
                names = [node.module or ""]
            else:
                names = []
            found += [f"{module.path.relative_to(ROOT)}:{node.lineno} imports {n}" for n in names
                      if any(n == f or n.startswith(f + ".") for f in CORE_FORBIDDEN)]
            if isinstance(node, ast.ImportFrom) and node.level:
                for source, banned in CORE_FORBIDDEN_NAMES.items():
                    if source.rpartition(".")[2] == (node.module or ""):
                        found += [f"{module.path.relative_to(ROOT)}:{node.lineno} imports "
                                  f"{source}.{a.name}" for a in node.names if a.name in banned]
    assert not found, "the routing core starts processes or writes outputs:\n" + "\n".join(found)


def test_private_network_arrays_are_read_only_by_the_network():
    readers = []
    files = [m.path for m in modules().values() if m.name != NETWORK_MODULE]
    for folder in ("tests", "benchmarks", "scripts"):
        files += sorted((ROOT / folder).rglob("*.py"))
    for path in files:
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
            if isinstance(node, ast.Attribute) and node.attr in PRIVATE_NETWORK_ATTRIBUTES:
                readers.append(f"{path.relative_to(ROOT)}:{node.lineno}: .{node.attr}")
    assert not readers, (f"private attributes of {NETWORK_MODULE} read elsewhere:\n"
                         + "\n".join(readers))


def test_every_module_has_a_docstring():
    missing = [str(m.path.relative_to(ROOT)) for m in modules().values()
               if not (ast.get_docstring(m.tree) or "").strip()]
    assert not missing, f"modules without a docstring: {missing}"


def test_architecture_doc_states_these_layers():
    order = " < ".join(name for name, _ in LAYERS)
    doc = (ROOT / "docs" / "architecture.md").read_text(encoding="utf-8")
    assert order in " ".join(doc.split()), (
        f"docs/architecture.md should state the layers of tests/test_architecture.py as "
        f"'{order}'")
