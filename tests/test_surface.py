"""The public surface stays honest: private implementation, exported names, old paths that warn.

- every module of the package is private (``_name``), a public module (:data:`PUBLIC`), or a
  deprecation alias of an old path, whose names are the same objects and warn on use;
- every name the docs, the README and the examples import or name is exported (in ``__all__``);
- the reference system imports only exported names;
- presets have one door, :meth:`MonitorConfig.preset`; the old ones warn and give the same config.
"""

from __future__ import annotations

import ast
import importlib
import json
import pkgutil
import re
import warnings
from pathlib import Path

import pytest

import progress_monitor
from progress_monitor import PRESETS, ConfigError, MonitorConfig, ProgressMonitor

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = Path(progress_monitor.__file__).parent

PUBLIC = (
    "progress_monitor",
    "progress_monitor.adapters",
    "progress_monitor.atomic",
    "progress_monitor.cli",
    "progress_monitor.detectors",
    "progress_monitor.offline",
    "progress_monitor.testing",
)
"""The public modules: the package, its subpackages users import by path, two utility modules."""


def _is_alias(name: str) -> bool:
    source = (PACKAGE.parent / (name.replace(".", "/") + ".py")).read_text(encoding="utf-8")
    return "alias_module(__name__," in source


MODULES = sorted(m.name for m in pkgutil.walk_packages(progress_monitor.__path__, prefix="progress_monitor."))
ALIASES = [m for m in MODULES if not any(p.startswith("_") for p in m.split(".")) and m not in PUBLIC]


def _private_home(alias: str) -> str:
    package, _, child = alias.rpartition(".")
    return f"{package}._{child}"


def test_every_module_is_private_public_or_a_deprecation_alias() -> None:
    assert set(PUBLIC) - {"progress_monitor"} <= set(MODULES)
    assert [m for m in ALIASES if not _is_alias(m)] == []
    assert len(ALIASES) == 43  # 12 top-level modules, 12 detectors, 13 offline, 4 adapters, 2 testing


@pytest.mark.parametrize("alias", ALIASES)
def test_an_old_module_path_gives_the_same_objects_and_warns(alias: str) -> None:
    old = importlib.import_module(alias)
    new = importlib.import_module(_private_home(alias))
    names = list(new.__all__)
    assert names, alias
    for name in names:
        with pytest.warns(DeprecationWarning, match=re.escape(f"{alias} is deprecated; ")):
            value = getattr(old, name)
        assert value is getattr(new, name), (alias, name)
    assert set(names) <= set(dir(old))


def test_the_warning_names_the_public_home_or_says_the_name_is_not_public() -> None:
    with pytest.warns(
        DeprecationWarning,
        match=re.escape("progress_monitor.monitor is deprecated; import it from progress_monitor"),
    ):
        exec("from progress_monitor.monitor import ProgressMonitor", {})
    with pytest.warns(
        DeprecationWarning,
        match=re.escape(
            "progress_monitor.offline.logs is deprecated; import it from progress_monitor.offline"
        ),
    ):
        exec("from progress_monitor.offline.logs import QueryRecord", {})
    with pytest.warns(
        DeprecationWarning,
        match=re.escape("progress_monitor.detectors.base is deprecated; check_int is not public API"),
    ):
        exec("from progress_monitor.detectors.base import check_int", {})


def test_an_old_path_has_no_attribute_its_new_home_lacks() -> None:
    old = importlib.import_module("progress_monitor.plan")
    with pytest.raises(
        AttributeError, match=re.escape("module 'progress_monitor.plan' has no attribute 'nope'")
    ):
        old.nope  # noqa: B018
    with pytest.raises(AttributeError):
        old.__test__  # noqa: B018  (dunders do not warn: doctest and pickle probe them)


@pytest.mark.parametrize("name", ["calibrate", "replay"])
def test_an_old_module_named_like_its_packages_function_still_calls_it(name: str) -> None:
    offline = importlib.import_module("progress_monitor.offline")
    function = getattr(importlib.import_module(f"progress_monitor.offline._{name}"), name)
    importlib.import_module(f"progress_monitor.offline.{name}")  # binds the alias on the package
    bound = getattr(offline, name)
    assert bound is function or getattr(bound, "_function", None) is function


@pytest.mark.parametrize("module", PUBLIC)
def test_every_exported_name_resolves_without_a_warning(module: str) -> None:
    mod = importlib.import_module(module)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for name in mod.__all__:
            if name in {"ProgressMonitorWrapper", "ProgressMonitorVectorWrapper"}:
                continue  # need gymnasium, the gym extra
            assert getattr(mod, name) is not None, (module, name)
    assert len(set(mod.__all__)) == len(mod.__all__)


# ---- what the docs and examples use is exported -------------------------------------------------

_FROM_IMPORT = re.compile(r"from (progress_monitor(?:\.\w+)*) import (?:\(([\w\s,]+)\)|([\w ,]+))")
_DOTTED = re.compile(r"(?<![\w/.])progress_monitor(?:\.\w+)+")


def _exported(dotted: str) -> str | None:
    """Why ``dotted`` (a module path, or a module path and a name) is not public API, else None."""
    parts = dotted.split(".")
    for cut in range(len(parts), 0, -1):
        module = ".".join(parts[:cut])
        if module in PUBLIC:
            rest = parts[cut:]
            if not rest:
                return None
            exported = importlib.import_module(module).__all__
            return (
                None
                if rest[0] in exported or rest[0].startswith("__")
                else f"{rest[0]} not in {module}.__all__"
            )
    return f"{dotted}: not a public module"


def _doc_files() -> list[Path]:
    return [
        ROOT / "README.md",
        *sorted((ROOT / "docs").glob("*.md")),
        *sorted((ROOT / "examples").glob("*.py")),
    ]


def _uses(text: str) -> list[tuple[int, str]]:
    found = []
    for number, line in enumerate(text.splitlines(), 1):
        if "deprecat" in line.lower():
            continue  # a note on an old path names it on a line that says it is deprecated
        found += [(number, m.group(0)) for m in _DOTTED.finditer(line)]
    for match in _FROM_IMPORT.finditer(text):
        number = text.count("\n", 0, match.start()) + 1
        names = (match.group(2) or match.group(3)).split(",")
        found += [(number, f"{match.group(1)}.{n.split(' as ')[0].strip()}") for n in names if n.strip()]
    return found


def test_every_name_the_docs_and_examples_use_is_exported() -> None:
    problems = [
        f"{path.relative_to(ROOT)}:{number}: {problem}"
        for path in _doc_files()
        for number, dotted in _uses(path.read_text(encoding="utf-8"))
        if (problem := _exported(dotted.rstrip("."))) is not None
    ]
    assert problems == []


def test_the_docs_check_catches_a_missing_name() -> None:
    assert _exported("progress_monitor.ProgressMonitor") is None
    assert _exported("progress_monitor.offline.iter_episodes") is None
    assert _exported("progress_monitor.nope") == "nope not in progress_monitor.__all__"
    assert _exported("progress_monitor.monitor.ProgressMonitor") == "monitor not in progress_monitor.__all__"
    assert (
        _exported("progress_monitor._monitor.ProgressMonitor") == "_monitor not in progress_monitor.__all__"
    )


# ---- the reference system uses the public API only ----------------------------------------------


def _core_imports(tree: ast.AST) -> list[tuple[int, str]]:
    found = []
    for node in ast.walk(tree):
        if (
            isinstance(node, ast.ImportFrom)
            and node.module
            and node.module.split(".")[0] == "progress_monitor"
        ):
            found += [(node.lineno, f"{node.module}.{alias.name}") for alias in node.names]
        elif isinstance(node, ast.Import):
            found += [(node.lineno, a.name) for a in node.names if a.name.split(".")[0] == "progress_monitor"]
    return found


def test_the_reference_system_imports_only_exported_names() -> None:
    problems = [
        f"{path.relative_to(ROOT)}:{line}: {problem}"
        for path in sorted((ROOT / "src" / "spr_reference").rglob("*.py"))
        for line, dotted in _core_imports(ast.parse(path.read_text(encoding="utf-8")))
        if (problem := _exported(dotted)) is not None
    ]
    assert problems == []


def test_the_import_scan_sees_every_form() -> None:
    tree = ast.parse(
        "import progress_monitor.plan\nfrom progress_monitor._plan import Plan\n"
        "def f():\n    from progress_monitor import Plan\n"
    )
    assert sorted(_core_imports(tree)) == [
        (1, "progress_monitor.plan"),
        (2, "progress_monitor._plan.Plan"),
        (4, "progress_monitor.Plan"),
    ]
    assert [_exported(d) for _, d in sorted(_core_imports(tree))] == [
        "plan not in progress_monitor.__all__",
        "_plan not in progress_monitor.__all__",
        None,
    ]


# ---- presets: one door ------------------------------------------------------------------------


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_the_old_preset_doors_warn_and_give_the_same_config(name: str, tmp_path: Path) -> None:
    config = MonitorConfig.preset(name)
    with pytest.warns(DeprecationWarning, match=re.escape("ProgressMonitor.from_preset(name) is deprecated")):
        monitor = ProgressMonitor.from_preset(name)
    assert monitor.config == config
    with pytest.warns(
        DeprecationWarning, match=re.escape('MonitorConfig.from_file("preset:NAME") is deprecated')
    ):
        assert MonitorConfig.from_file(f"preset:{name}") == config
    from progress_monitor._presets import preset_config

    with pytest.warns(DeprecationWarning, match=re.escape("preset_config(name) is deprecated")):
        assert preset_config(name) == config
    path = tmp_path / "cfg.json"
    path.write_text(json.dumps(config.model_dump(mode="json")))
    from progress_monitor.cli import config_argument

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert config_argument(f"preset:{name}") == config == config_argument(str(path))


def test_an_unknown_preset_names_the_valid_ones() -> None:
    with pytest.raises(ConfigError, match=re.escape("unknown preset; valid names: paper, sprvla")):
        MonitorConfig.preset("nope")


def test_no_code_of_the_project_takes_an_old_preset_door() -> None:
    old = re.compile(r"\.from_preset\(|preset_config\(|from_file\(\s*[\"']preset:")
    allowed = {
        PACKAGE / "_monitor.py",
        PACKAGE / "_presets.py",
        PACKAGE / "_config.py",
        Path(__file__).resolve(),
    }
    offenders = [
        f"{p.relative_to(ROOT)}:{number}"
        for folder in ("src", "tests", "examples", "benchmarks", "docs")
        for p in sorted((ROOT / folder).rglob("*"))
        if p.suffix in {".py", ".md"} and p.resolve() not in allowed
        for number, line in enumerate(p.read_text(encoding="utf-8").splitlines(), 1)
        if old.search(line) and "deprecat" not in line.lower()
    ]
    assert offenders == []


# ---- one lazy-export helper -------------------------------------------------------------------


def test_every_lazy_package_uses_the_one_lazy_export_helper() -> None:
    """A module ``__getattr__`` comes from ``lazy_exports`` or ``alias_module``; the only one written
    out wraps the helper (the model package checks for torch first)."""
    written, assigned = [], set()
    for path in sorted((ROOT / "src").rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in tree.body:
            if isinstance(node, ast.FunctionDef) and node.name == "__getattr__":
                written.append(str(path.relative_to(ROOT)))
            elif isinstance(node, ast.Assign) and isinstance(node.value, ast.Call):
                targets = [n.id for t in node.targets for n in ast.walk(t) if isinstance(n, ast.Name)]
                if "__getattr__" in targets and isinstance(node.value.func, ast.Name):
                    assigned.add(node.value.func.id)
    assert written == ["src/spr_reference/model/__init__.py"]
    assert assigned == {"lazy_exports", "alias_module"}
    source = (ROOT / "src/spr_reference/model/__init__.py").read_text(encoding="utf-8")
    assert "lazy_exports(__name__, _HOME, globals())" in source
