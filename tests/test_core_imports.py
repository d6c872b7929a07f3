"""The core stays light: it imports without torch, simulators, numpy or the reference system."""

from __future__ import annotations

import ast
import pathlib
import subprocess
import sys

import pytest

import progress_monitor

CORE = pathlib.Path(progress_monitor.__file__).parent
HEAVY = ("torch", "robosuite", "mujoco", "libero", "numpy", "transformers", "spr_reference", "matplotlib")

BLOCKER = """
import importlib.abc, sys
class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split('.')[0] in {blocked!r}:
            raise ImportError('blocked for this test: ' + name)
sys.meta_path.insert(0, Block())
import pytest

import progress_monitor
from progress_monitor import MonitorConfig, ProgressMonitor, Plan, parse_plan, format_plan
m = ProgressMonitor(MonitorConfig.preset('paper')); m.reset('task')
d = m.step(format_plan(Plan(count=1)))
assert d.instruction == 'task'
loaded = sorted(n for n in sys.modules if n.split('.')[0] in {blocked!r})
assert not loaded, loaded
print('ok')
"""


def test_core_imports_and_runs_with_heavy_packages_unavailable():
    code = BLOCKER.format(blocked=set(HEAVY))
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "ok"


def test_no_core_module_imports_heavy_packages_at_top_level():
    offenders = []
    for path in CORE.rglob("*.py"):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in tree.body:
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module]
            offenders += [f"{path.name}: {n}" for n in names if n.split(".")[0] in HEAVY]
    assert offenders == []


def test_core_never_imports_the_reference_system_anywhere():
    offenders = []
    for path in CORE.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("spr_reference"):
                offenders.append(path.name)
            if isinstance(node, ast.Import) and any(a.name.startswith("spr_reference") for a in node.names):
                offenders.append(path.name)
    assert offenders == []


SPR_WITHOUT_NUMPY = """
import importlib.abc, sys
class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split('.')[0] in {blocked!r}:
            raise ModuleNotFoundError(f"No module named {{name!r}}", name=name)
sys.meta_path.insert(0, Block())
from spr_reference.cli import main
sys.exit(main({argv!r}))
"""


@pytest.mark.parametrize("argv", [["--help"], ["collect", "--help"], ["demo", "--out", "x"]])
def test_spr_on_a_core_only_install_names_the_extra_to_install(argv):
    """A core-only install has no numpy: ``spr`` says what to install, with no traceback."""
    code = SPR_WITHOUT_NUMPY.format(blocked=set(HEAVY) - {"spr_reference"}, argv=argv)
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert (result.returncode, result.stdout) == (2, "")
    assert result.stderr == (
        "spr: error: No module named 'numpy': spr needs the 'sim' extra: "
        'pip install -e ".[sim]" (from a progress-monitor clone)\n'
    )


def _module_imports(root: pathlib.Path) -> dict[str, set[str]]:
    """Each module of the package -> the package's modules it imports (anywhere in it, except
    ``if TYPE_CHECKING:`` blocks); a child importing its own package does not count."""
    files = {}
    for path in root.rglob("*.py"):
        parts = path.relative_to(root.parent).with_suffix("").parts
        files[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path

    def home(name: str) -> str:
        while name and name not in files:
            name = name.rpartition(".")[0]
        return name

    edges: dict[str, set[str]] = {name: set() for name in files}
    for name, path in files.items():
        tree = ast.parse(path.read_text(encoding="utf-8"))
        typing_only = {id(n) for top in tree.body if isinstance(top, ast.If) for n in ast.walk(top)}
        for node in ast.walk(tree):
            if id(node) in typing_only:
                continue
            if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                targets = [home(f"{node.module}.{a.name}") for a in node.names]
            elif isinstance(node, ast.Import):
                targets = [home(a.name) for a in node.names]
            else:
                continue
            edges[name] |= {t for t in targets if t and t != name and not name.startswith(f"{t}.")}
    return edges


def _circles(edges: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected groups of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    found = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in sorted(edges[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = []
            while (w := stack.pop()) != v:
                group.append(w)
            if group:
                found.append(sorted([v, *group]))

    for v in sorted(edges):
        if v not in index:
            visit(v)
    return found


def test_the_core_has_no_import_circle() -> None:
    edges = _module_imports(pathlib.Path(progress_monitor.__file__).parent)
    assert "progress_monitor.offline._readers" in edges["progress_monitor.offline._logs"]
    assert _circles(edges) == []


def test_the_circle_check_finds_a_circle() -> None:
    assert _circles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _circles({"a": {"b"}, "b": set()}) == []
