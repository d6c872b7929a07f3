"""``import progress_monitor`` loads nothing heavy: every exported name loads on first use, unchanged."""

from __future__ import annotations

import ast
import importlib
import re
import subprocess
import sys
from pathlib import Path

import pytest

import progress_monitor

INIT = Path(progress_monitor.__file__)


def _run(code: str) -> str:
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert result.returncode == 0, result.stderr
    return result.stdout.strip()


def test_a_bare_import_loads_no_pydantic_no_offline_and_no_monitor() -> None:
    loaded = _run(
        "import sys, progress_monitor\n"
        "print(sorted(m for m in sys.modules if m.startswith(('pydantic', 'progress_monitor.'))))"
    )
    assert loaded == "['progress_monitor._lazy']"  # the export helper: importlib and nothing else


def test_reading_answers_needs_no_pydantic() -> None:
    code = (
        "import sys\nfrom progress_monitor import Plan, format_plan, parse_plan\n"
        "assert parse_plan(format_plan(Plan(count=1))).count == 1\nprint('pydantic' in sys.modules)"
    )
    assert _run(code) == "False"


@pytest.mark.parametrize("name", progress_monitor.__all__)
def test_every_name_is_the_object_of_its_home_module(name: str) -> None:
    if name == "__version__":
        assert isinstance(progress_monitor.__version__, str)
        return
    if name == "lazy_exports":  # the helper the package itself runs on, imported eagerly
        assert progress_monitor.lazy_exports is importlib.import_module("progress_monitor._lazy").lazy_exports
        return
    home = progress_monitor._HOMES[name]
    assert getattr(progress_monitor, name) is getattr(importlib.import_module(home), name)


def test_the_type_checking_imports_are_the_exports() -> None:
    tree = ast.parse(INIT.read_text(encoding="utf-8"))
    block = next(node for node in tree.body if isinstance(node, ast.If))  # if TYPE_CHECKING:
    imported = {
        alias.name: node.module
        for node in block.body
        if isinstance(node, ast.ImportFrom)
        for alias in node.names
    }
    assert imported == progress_monitor._HOMES
    assert set(imported) | {"__version__", "lazy_exports"} == set(progress_monitor.__all__)


def test_submodules_still_resolve_as_attributes_in_a_fresh_process() -> None:
    code = (
        "import progress_monitor as pm\n"
        "import warnings; warnings.simplefilter('ignore', DeprecationWarning)\n"
        "print(pm.offline.iter_episodes.__name__, pm.parser.parse_plan is pm.parse_plan)"
    )
    assert _run(code) == "iter_episodes True"


def test_an_unknown_name_raises_attribute_error() -> None:
    with pytest.raises(AttributeError, match=re.escape("module 'progress_monitor' has no attribute 'nope'")):
        progress_monitor.nope  # noqa: B018
    with pytest.raises(ImportError, match="cannot import name 'nope'"):
        exec("from progress_monitor import nope", {})


def test_dir_lists_every_export() -> None:
    assert set(progress_monitor.__all__) <= set(dir(progress_monitor))
