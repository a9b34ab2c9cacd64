"""The package's import structure as docs/architecture.md draws it: every import goes down its layer table, no
cycles (between modules, or between packages), no library module imports a command, and the command line is built
without the heavy libraries."""

from __future__ import annotations

import ast
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PACKAGE = ROOT / "dsecmod"
HEAVY = ("numpy", "numba", "torch", "h5py", "cv2", "rerun", "hdf5plugin", "webdataset", "ray", "matplotlib")


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def import_graph() -> dict[str, set[str]]:
    """Module -> the dsecmod modules it imports, at its top or inside functions (TYPE_CHECKING blocks left out)."""
    modules = {module_name(p): p for p in PACKAGE.rglob("*.py") if "annotations" not in p.parts}
    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        tree = ast.parse(path.read_text())
        skipped = {
            id(n)
            for node in ast.walk(tree)
            if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test)
            for n in ast.walk(node)
        }
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        targets: set[str] = set()
        for node in ast.walk(tree):
            if id(node) in skipped:
                continue
            if isinstance(node, ast.Import):
                targets.update(a.name for a in node.names)
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                    base = ".".join(anchor + ([base] if base else []))
                targets.add(base)
                targets.update(f"{base}.{a.name}" for a in node.names)
        graph[name] = {t for t in targets if t in modules and t != name}
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one node (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in graph:
        if v not in index:
            visit(v)
    return found


def layer(module: str) -> str:
    """A module's unit in the layer picture: its subpackage (dsecmod.labels.formats -> dsecmod.labels), or itself."""
    return ".".join(module.split(".")[:2])


def documented_layers() -> dict[str, int]:
    """Unit -> layer, from the table under the `layers` marker of docs/architecture.md."""
    text = (ROOT / "docs" / "architecture.md").read_text()
    table = text[text.index("<!-- layers:") :].split("\n\n")[0]
    layers = {}
    for number, units in re.findall(r"^\| (\d+) \| ([^|]+) \|", table, re.M):
        for unit in re.findall(r"`([^`]+)`", units):
            layers[f"dsecmod.{unit}"] = int(number)
    return layers


def test_every_import_goes_down_the_documented_layers() -> None:
    layers = documented_layers()
    graph = import_graph()
    units = {layer(m) for m in graph} - {"dsecmod"}
    assert units == set(layers), "docs/architecture.md's layer table lists every unit, and only those"
    upward = sorted(
        f"{m} -> {t}"
        for m, targets in graph.items()
        for t in targets
        if layer(m) != "dsecmod" and layer(t) not in (layer(m), "dsecmod") and layers[layer(t)] >= layers[layer(m)]
    )
    assert upward == []


def test_no_module_imports_another_that_imports_it_back() -> None:
    assert cycles(import_graph()) == []


def test_packages_form_layers_without_cycles() -> None:
    graph = import_graph()
    packages: dict[str, set[str]] = {layer(m): set() for m in graph}
    for module, targets in graph.items():
        packages[layer(module)].update(layer(t) for t in targets if layer(t) not in (layer(module), "dsecmod"))
    assert cycles(packages) == []


def test_no_library_module_imports_a_command() -> None:
    offenders = {
        m: sorted(t for t in targets if t.startswith("dsecmod.commands"))
        for m, targets in import_graph().items()
        if not m.startswith("dsecmod.commands") and m != "dsecmod.__main__"
    }
    assert {m: t for m, t in offenders.items() if t} == {}


def test_the_cycle_finder_finds_a_cycle() -> None:
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


@pytest.mark.parametrize("argv", [["--version"], ["--help"], ["convert", "--help"], ["baseline", "train", "--help"]])
def test_the_command_line_starts_without_heavy_libraries(argv: list[str]) -> None:
    """Building the parser and answering --help / --version imports none of HEAVY (the start-up budget; timed by
    tools/bench/bench_startup.py)."""
    code = (
        "import sys\nfrom dsecmod.commands import main\ntry:\n    main(sys.argv[1:])\nexcept SystemExit:\n    pass\n"
        f"print(sorted(m for m in {HEAVY!r} if m in sys.modules))"
    )
    result = subprocess.run([sys.executable, "-c", code, *argv], capture_output=True, text=True, cwd=ROOT)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip().splitlines()[-1] == "[]"
