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
