"""The dependency order of docs/architecture.md, held against every module's imports (function-level ones
included): no import from a later layer, no private name across modules, no cycle; and ``import teleop_mj``
stays light."""

from __future__ import annotations

import ast
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "architecture.md"


def layers(doc: Path = DOC) -> dict[str, int]:
    """{name: layer} from the doc's numbered list (``1. `a`, `b`: what they hold``)."""
    out: dict[str, int] = {}
    for line in doc.read_text(encoding="utf-8").splitlines():
        m = re.match(r"(\d+)\. (.*?): ", line)
        if m:
            for name in re.findall(r"`([\w.]+)`", m.group(2)):
                out[name] = int(m.group(1))
    return out


def one_line(doc: Path = DOC) -> list[list[str]]:
    """The doc's ``a, b -> c -> ...`` summary, as a list of layers."""
    line = next(x for x in doc.read_text(encoding="utf-8").splitlines() if " -> " in x)
    return [[n.strip() for n in part.split(",")] for part in line.split(" -> ")]


def modules(root: Path) -> dict[str, Path]:
    """{dotted module name: file} of the package teleop_mj under ``root``."""
    def name(p: Path) -> str:
        parts = list(p.relative_to(root).with_suffix("").parts)
        return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
    return {name(p): p for p in sorted((root / "teleop_mj").rglob("*.py"))}


def imports(root: Path) -> tuple[dict[str, set[str]], list[str]]:
    """(graph {module: modules it imports}, private names taken across modules) for every module of the
    package, reading ``import``, ``from ... import`` (relative too), ``import_module("teleop_mj.x")`` and
    ``module._name`` on an imported module."""
    mods = modules(root)
    graph: dict[str, set[str]] = {m: set() for m in mods}
    private: list[str] = []
    for m, path in mods.items():
        tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
        package = m.split(".") if path.name == "__init__.py" else m.split(".")[:-1]
        aliases: dict[str, str] = {}  # local name -> teleop_mj module it is bound to
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package[: len(package) - (node.level - 1)]
                    target = ".".join(base + ([node.module] if node.module else []))
                else:
                    target = node.module or ""
                for a in node.names:
                    full = f"{target}.{a.name}"
                    dest = full if full in mods else target
                    if dest not in mods or dest == m:
                        continue
                    graph[m].add(dest)
                    if full in mods:
                        aliases[a.asname or a.name] = full
                    elif a.name.startswith("_") and not a.name.startswith("__"):
                        private.append(f"{m} imports the private name {a.name} from {target}")
            elif isinstance(node, ast.Import):
                for a in node.names:
                    if a.name in mods and a.name != m:
                        graph[m].add(a.name)
                        if a.asname:
                            aliases[a.asname] = a.name
            elif (isinstance(node, ast.Call) and getattr(node.func, "id", getattr(node.func, "attr", "")) == "import_module"
                  and node.args and isinstance(node.args[0], ast.Constant) and node.args[0].value in mods):
                graph[m].add(node.args[0].value)  # import_module("teleop_mj.x"): an import all the same
        for node in ast.walk(tree):
            if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in aliases
                    and node.attr.startswith("_") and not node.attr.startswith("__")):
                private.append(f"{m} uses the private name {node.attr} of {aliases[node.value.id]}")
    return graph, private


def layer_of(module: str, table: dict[str, int]) -> int | None:
    """The layer of the longest name in ``table`` that is the module or one of its packages."""
    rel = module[len("teleop_mj."):] if module.startswith("teleop_mj.") else module
    best = None
    for name, layer in table.items():
        if rel == name or rel.startswith(name + "."):
            if best is None or len(name) > len(best):
                best = name
    return None if best is None else table[best]


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                found.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


# packages that must not import one another although the layers would allow it: (importer, imported)
APART = (("physics", "control"),)  # the plant makes a Measurement (layer 1), it needs no controller


def crossings(graph: dict[str, set[str]], apart=APART) -> list[str]:
    """Every import of a module of ``b`` by a module of ``a`` for (a, b) in ``apart``, one line each."""
    def inside(module: str, package: str) -> bool:
        return module == f"teleop_mj.{package}" or module.startswith(f"teleop_mj.{package}.")
    return [f"{m} imports {d}: {a}/ must import nothing from {b}/" for a, b in apart
            for m, targets in sorted(graph.items()) if inside(m, a) for d in sorted(targets) if inside(d, b)]


def problems(root: Path, table: dict[str, int]) -> list[str]:
    """Every breach of the order in the package under ``root``, one line each."""
    graph, private = imports(root)
    out = [f"{m} has no layer in docs/architecture.md: add it to a layer" for m in graph if layer_of(m, table) is None]
    for m, targets in sorted(graph.items()):
        lm = layer_of(m, table)
        for d in sorted(targets):
            ld = layer_of(d, table)
            if lm is not None and ld is not None and ld > lm:
                out.append(f"{m} (layer {lm}) imports {d} (layer {ld}), a later layer")
    out += [f"import cycle: {', '.join(c)}" for c in cycles(graph)]
    return out + crossings(graph) + private


# ------------------------------------------------------------------ the project
def test_every_module_keeps_the_documented_order():
    table = layers()
    assert table, f"no layers read from {DOC}"
    assert problems(ROOT, table) == []


def test_the_one_line_order_is_the_numbered_layers():
    table = layers()
    by_layer = [sorted(n for n, k in table.items() if k == i) for i in range(1, max(table.values()) + 1)]
    line = one_line()
    assert len(line) == len(by_layer), f"{DOC}: the one-line order has {len(line)} layers, the list {len(by_layer)}"
    for i, (names, listed) in enumerate(zip(line, by_layer), 1):
        assert set(names) <= set(listed), f"{DOC}: layer {i} of the one-line order names {names}, the list {listed}"


def test_physics_imports_nothing_from_control():
    graph, _ = imports(ROOT)
    assert crossings(graph) == []
    assert "teleop_mj.measurement" in graph["teleop_mj.physics.plant"]  # where its Measurement now comes from


def test_result_imports_no_output():
    graph, _ = imports(ROOT)
    assert not [d for d in graph["teleop_mj.result"] if d.startswith("teleop_mj.outputs")]


def test_nothing_imports_cli():
    graph, _ = imports(ROOT)
    assert sorted(m for m, t in graph.items() if "teleop_mj.cli" in t) == ["teleop_mj.__main__"]


def test_import_teleop_mj_is_light():
    heavy = ("gymnasium", "matplotlib", "dask")
    probe = f"import sys; print(sorted(m for m in {heavy!r} if m in sys.modules))"
    for code in ("import teleop_mj", "import teleop_mj as tm; tm.preset('lift'); tm.controllers()",
                 "import teleop_mj.api"):
        p = subprocess.run([sys.executable, "-c", f"{code}; {probe}"], capture_output=True, text=True, timeout=120)
        assert p.returncode == 0 and p.stdout.strip() == "[]", (code, p.stdout, p.stderr)
    # the probe sees a heavy module once it is imported (the figures need matplotlib)
    p = subprocess.run([sys.executable, "-c", f"import teleop_mj.outputs.figures; {probe}"], capture_output=True,
                       text=True, timeout=120)
    assert p.returncode == 0 and "matplotlib" in p.stdout, p.stderr


# ------------------------------------------------------------------ the checker itself
def _tree(tmp_path: Path, files: dict[str, str]) -> Path:
    for rel, text in files.items():
        f = tmp_path / "teleop_mj" / rel
        f.parent.mkdir(parents=True, exist_ok=True)
        f.write_text(textwrap.dedent(text))
    return tmp_path


TABLE = {"teleop_mj": 1, "low": 1, "mid": 2, "high": 3, "control": 2, "physics": 3}


def test_the_checker_passes_an_ordered_tree(tmp_path):
    root = _tree(tmp_path, {"__init__.py": "", "low.py": "X = 1\n", "mid/__init__.py": "",
                            "mid/a.py": "from teleop_mj.low import X\nfrom . import b\n", "mid/b.py": "",
                            "high.py": "def f():\n    from teleop_mj.mid import a\n    return a.b\n"})
    assert problems(root, TABLE) == []


@pytest.mark.parametrize("files, expected", [
    ({"low.py": "def f():\n    from teleop_mj import high\n", "high.py": ""},
     "teleop_mj.low (layer 1) imports teleop_mj.high (layer 3), a later layer"),
    ({"mid/__init__.py": "", "mid/a.py": "from .b import Y\n", "mid/b.py": "def g():\n    from teleop_mj.mid.a import Z\n"},
     "import cycle: teleop_mj.mid.a, teleop_mj.mid.b"),
    ({"low.py": "_hidden = 1\n", "high.py": "from teleop_mj.low import _hidden\n"},
     "teleop_mj.high imports the private name _hidden from teleop_mj.low"),
    ({"low.py": "_hidden = 1\n", "high.py": "from teleop_mj import low\n\ndef f():\n    return low._hidden\n"},
     "teleop_mj.high uses the private name _hidden of teleop_mj.low"),
    ({"low.py": "from importlib import import_module\nimport_module('teleop_mj.high')\n", "high.py": ""},
     "teleop_mj.low (layer 1) imports teleop_mj.high (layer 3), a later layer"),
    ({"other.py": ""}, "teleop_mj.other has no layer in docs/architecture.md: add it to a layer"),
    ({"control/__init__.py": "", "control/c.py": "", "physics/__init__.py": "",
      "physics/plant.py": "def f():\n    from teleop_mj.control import c\n"},
     "teleop_mj.physics.plant imports teleop_mj.control.c: physics/ must import nothing from control/"),
])
def test_the_checker_finds_a_planted_breach(tmp_path, files, expected):
    root = _tree(tmp_path, {"__init__.py": "", **files})
    assert expected in problems(root, TABLE)
