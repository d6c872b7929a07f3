"""Settings for the whole suite: no test may depend on how fast the machine runs it.

Hypothesis by default fails an example that takes over 200 ms (``deadline``) and a strategy that
generates data slowly (the ``too_slow`` health check): both depend on machine load, so both are
off for every property test here. Each test's own ``@settings`` still chooses its example count.
"""

from __future__ import annotations

import importlib.util
import types
from collections.abc import Callable
from pathlib import Path

import pytest
from hypothesis import HealthCheck, settings

settings.register_profile("no-timing", deadline=None, suppress_health_check=[HealthCheck.too_slow])
settings.load_profile("no-timing")


_BENCHMARKS = Path(__file__).resolve().parent.parent / "benchmarks"


@pytest.fixture(scope="session")
def benchmark_script() -> Callable[[str], types.ModuleType]:
    """Load ``benchmarks/<name>.py`` as a module (the scripts are not a package), once per name."""
    loaded: dict[str, types.ModuleType] = {}

    def load(name: str) -> types.ModuleType:
        if name not in loaded:
            spec = importlib.util.spec_from_file_location(name, _BENCHMARKS / f"{name}.py")
            assert spec is not None and spec.loader is not None
            module = importlib.util.module_from_spec(spec)
            spec.loader.exec_module(module)
            loaded[name] = module
        return loaded[name]

    return load
