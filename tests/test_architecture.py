"""The package map of docs/architecture.md, checked: no import circle, imports only along the map,
and no module over 400 lines without a stated reason.

Imports are read from the source (``ast``), so nothing heavy is imported: every ``import`` and
``from ... import`` of ``spr_reference`` counts, also inside functions (lazy imports are still
dependencies), except those under ``if TYPE_CHECKING:`` (annotations only).
"""

from __future__ import annotations

import ast
import re
from collections import defaultdict
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"
LIMIT = 400
REASON = re.compile(r"^Over 400 lines: \S.*", re.MULTILINE)

# What each package of spr_reference may import (docs/architecture.md, "Package map").
# "app" is the top level: cli, collect, demo. The core (progress_monitor) may be imported by all.
ALLOWED = {
    "sim": set(),
    "expert": {"sim"},
    "conditions": {"sim"},
    "demos": {"sim"},
    "loop": {"sim", "conditions"},
    "curation": {"sim", "demos", "expert"},
    "model": {"curation"},
    "eval": {"sim", "expert", "conditions", "loop", "model"},
    "viz": set(),
    "app": {"sim", "expert", "conditions", "demos", "loop", "curation", "model", "eval", "viz"},
}


def _modules() -> dict[str, Path]:
    out = {}
    for path in sorted((SRC / "spr_reference").rglob("*.py")):
        parts = list(path.relative_to(SRC).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = path
    return out


MODULES = _modules()


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def runtime_imports(path: Path) -> set[str]:
    """The ``spr_reference`` modules ``path`` imports at run time (see the module docstring)."""
    found: set[str] = set()

    class Visitor(ast.NodeVisitor):
        def visit_If(self, node: ast.If) -> None:
            if _is_type_checking(node.test):
                for child in node.orelse:
                    self.visit(child)
            else:
                self.generic_visit(node)

        def visit_Import(self, node: ast.Import) -> None:
            found.update(a.name for a in node.names if a.name.split(".")[0] == "spr_reference")

        def visit_ImportFrom(self, node: ast.ImportFrom) -> None:
            if node.module and node.module.split(".")[0] == "spr_reference":
                found.add(node.module)
                found.update(
                    f"{node.module}.{a.name}" for a in node.names if f"{node.module}.{a.name}" in MODULES
                )

    Visitor().visit(ast.parse(path.read_text(encoding="utf-8")))
    return {name for name in found if name in MODULES}


def package(module: str) -> str:
    """``spr_reference.sim.env`` -> ``sim``; the top-level modules -> ``app`` (``_lazy``: ``lazy``)."""
    parts = module.split(".")
    if len(parts) == 1 or parts[1] == "_lazy":
        return "lazy" if len(parts) > 1 else "app"
    return parts[1] if parts[1] in ALLOWED else "app"


GRAPH = {module: runtime_imports(path) - {module} for module, path in MODULES.items()}


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one node (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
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
                out.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


@pytest.mark.parametrize(
    ("graph", "expected"),
    [
        ({"a": {"b"}, "b": set()}, []),
        ({"a": {"b"}, "b": {"a"}}, [["a", "b"]]),
        ({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}, [["a", "b", "c"]]),
        ({"a": {"a"}}, []),
    ],
)
def test_the_cycle_finder(graph: dict[str, set[str]], expected: list[list[str]]) -> None:
    assert cycles(graph) == expected


def test_no_module_import_circle() -> None:
    assert cycles(GRAPH) == []


def test_no_package_import_circle() -> None:
    packages: dict[str, set[str]] = defaultdict(set)
    for module, targets in GRAPH.items():
        packages[package(module)].update(package(t) for t in targets if package(t) != package(module))
    assert cycles(dict(packages)) == []


def test_packages_import_only_along_the_map() -> None:
    wrong = sorted(
        f"{module} imports {target}"
        for module, targets in GRAPH.items()
        for target in targets
        if package(target) not in {package(module), "lazy"}
        and package(target) not in ALLOWED[package(module)]
    )
    assert wrong == []


def test_perturbations_never_import_the_env() -> None:
    """The conditions act on an env through PerturbationTarget only; the harness never imports them."""
    for module, targets in GRAPH.items():
        if package(module) == "conditions":
            assert "spr_reference.sim.env" not in targets, module
        if package(module) == "sim":
            assert not {t for t in targets if package(t) == "conditions"}, module


def _docstring(path: Path) -> str:
    return ast.get_docstring(ast.parse(path.read_text(encoding="utf-8"))) or ""


def test_modules_over_400_lines_state_why() -> None:
    long = {
        str(path.relative_to(SRC)): len(path.read_text(encoding="utf-8").splitlines())
        for path in sorted(SRC.rglob("*.py"))
    }
    missing = sorted(
        f"{name} ({lines} lines)"
        for name, lines in long.items()
        if lines > LIMIT and not REASON.search(_docstring(SRC / name))
    )
    assert missing == [], "modules over 400 lines need an 'Over 400 lines: <reason>' docstring line"


def test_the_reason_rule_reads_docstrings() -> None:
    assert REASON.search("A module.\n\nOver 400 lines: one grammar.")
    assert not REASON.search("A module.\n\nOver 400 lines:")
    assert not REASON.search("It is over 400 lines: no.")


def _members(protocol: type) -> set[str]:
    names = {n for n in vars(protocol) if not n.startswith("_")}
    return names | set(getattr(protocol, "__annotations__", {}))


def test_the_env_offers_everything_a_perturbation_may_touch() -> None:
    """SimEnv implements PerturbationTarget; the specs implement Perturbation and ModelExtension."""
    pytest.importorskip("numpy")
    pytest.importorskip("pydantic")
    import inspect

    from spr_reference.conditions.perturbations import Distractor, Paraphrase, PerturbationSet
    from spr_reference.sim.env import SimEnv
    from spr_reference.sim.perturbable import ModelExtension, Perturbation, Perturbations, PerturbationTarget

    set_in_init = set(re.findall(r"self\.(\w+)(?::[^=\n]*)? = ", inspect.getsource(SimEnv.__init__)))
    assert {"task", "config", "goals"} <= set_in_init
    assert sorted(_members(PerturbationTarget) - set(dir(SimEnv)) - set_in_init) == []
    for spec in (Distractor(), Paraphrase()):
        assert sorted(_members(Perturbation) - set(dir(spec))) == []
    assert sorted(_members(ModelExtension) - set(dir(Distractor()))) == []
    assert sorted(_members(Perturbations) - set(dir(PerturbationSet()))) == []
    assert Distractor(count=2).bodies == ("distractor0_main", "distractor1_main")
    assert PerturbationSet(items=[Distractor()]).extension == Distractor()
