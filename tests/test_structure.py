"""The package's import structure: no circle, and the compiled wing depends on the plain layer, never the reverse.

Every ``import`` / ``from ... import`` of a ``fjr_mujoco`` module is read with :mod:`ast` (top-level and inside
functions alike: a lazy import is still a dependency). The layering asserted is the one
``fjr_mujoco/compiled/__init__.py`` documents.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "fjr_mujoco"
#: modules the compiled wing must never import: they sit above it (front ends, the run builder, the Python loop's
#: front door that dispatches to the compiled one)
ABOVE_COMPILED = ("fjr_mujoco.simulate", "fjr_mujoco.run", "fjr_mujoco.cli", "fjr_mujoco.sweep", "fjr_mujoco.compare",
                  "fjr_mujoco.paper", "fjr_mujoco.perturb", "fjr_mujoco.render", "fjr_mujoco.plots")


def module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports_of(path: Path) -> set[str]:
    """The fjr_mujoco modules ``path`` imports (``from fjr_mujoco import x`` counts as fjr_mujoco.x when x is a
    module, else as fjr_mujoco)."""
    me = module_name(path)
    pkg = me if path.name == "__init__.py" else me.rpartition(".")[0]
    out = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name.split(".")[0] == "fjr_mujoco"}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg.split(".")[: len(pkg.split(".")) - node.level + 1]
                name = ".".join(base + ([node.module] if node.module else []))
            else:
                name = node.module or ""
            if name.split(".")[0] != "fjr_mujoco":
                continue
            for a in node.names:
                sub = f"{name}.{a.name}"
                is_module = (PACKAGE.parent / Path(*sub.split("."))).with_suffix(".py").exists() or \
                    (PACKAGE.parent / Path(*sub.split(".")) / "__init__.py").exists()
                out.add(sub if is_module else name)
    out.discard(me)
    return out


def graph() -> dict[str, set[str]]:
    return {module_name(p): imports_of(p) for p in sorted(PACKAGE.rglob("*.py"))}


def parents(name: str) -> list[str]:
    """A module's enclosing packages (importing a.b.c runs a/__init__ and a/b/__init__ first)."""
    parts = name.split(".")
    return [".".join(parts[:k]) for k in range(1, len(parts))]


def cycles(g: dict[str, set[str]]) -> list[list[str]]:
    """Every strongly connected component of more than one module (Tarjan), each a sorted list of names."""
    edges = {m: {d for d in ds if d in g} for m, ds in g.items()}
    index, low, stack, on, out, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in edges[v]:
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
                out.append(sorted(comp))

    for v in edges:
        if v not in index:
            visit(v)
    return out


def test_no_import_circle():
    assert cycles(graph()) == []


def test_compiled_wing_never_imports_upward():
    bad = {m: sorted(d for d in ds if d.startswith(ABOVE_COMPILED)) for m, ds in graph().items()
           if m.startswith("fjr_mujoco.compiled")}
    assert {m: d for m, d in bad.items() if d} == {}


def test_plain_layer_never_imports_the_compiled_wing():
    """Only the front door (simulate's backend dispatch) and the modules above it may import fjr_mujoco.compiled;
    controllers, the result, the robot model and the shared step-loop module never do."""
    below = ("fjr_mujoco.controllers", "fjr_mujoco.stepping", "fjr_mujoco.result", "fjr_mujoco.robot",
             "fjr_mujoco.reference", "fjr_mujoco.bounds", "fjr_mujoco.errors", "fjr_mujoco.atomic")
    bad = {m: sorted(d for d in ds if d.startswith("fjr_mujoco.compiled")) for m, ds in graph().items()
           if m.startswith(below)}
    assert {m: d for m, d in bad.items() if d} == {}


@pytest.mark.parametrize("g,expect", [
    ({"a": {"b"}, "b": {"a"}, "c": set()}, [["a", "b"]]),
    ({"a": {"b"}, "b": {"c"}, "c": set()}, []),
    ({"p": {"p.x"}, "p.x": set()}, []),  # a package importing its own submodule
    ({"p": {"p.x"}, "p.x": {"p"}}, [["p", "p.x"]]),  # ... which imports the package back: a circle
])
def test_cycle_finder_sees_a_circle(g, expect):
    """The checker itself: a planted circle is found, a chain and a package's own submodule are not circles."""
    assert cycles(g) == expect


def test_upward_import_is_detected(tmp_path, monkeypatch):
    """A compiled module that imports fjr_mujoco.simulate (the old fastpath did, inside functions) is reported."""
    fake = tmp_path / "fjr_mujoco" / "compiled"
    fake.mkdir(parents=True)
    (tmp_path / "fjr_mujoco" / "__init__.py").write_text("")
    (fake / "__init__.py").write_text("from fjr_mujoco.compiled.loop import f\n")
    (fake / "loop.py").write_text("def f():\n    from fjr_mujoco.simulate import BASE_SIGNALS\n")
    (tmp_path / "fjr_mujoco" / "simulate.py").write_text("from fjr_mujoco import compiled\n")
    monkeypatch.setattr(__import__(__name__), "PACKAGE", tmp_path / "fjr_mujoco")
    g = graph()
    assert g["fjr_mujoco.compiled.loop"] == {"fjr_mujoco.simulate"}
    assert cycles(g) == [["fjr_mujoco.compiled", "fjr_mujoco.compiled.loop", "fjr_mujoco.simulate"]]
