"""Skip the simulation tests of the evaluation when the sim extra is missing."""

from __future__ import annotations

import importlib.util

import pytest

HAS_SIM = importlib.util.find_spec("robosuite") is not None and importlib.util.find_spec("libero") is not None


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    skip = pytest.mark.skip(reason="the simulation extra is not installed (pip install -e '.[sim]')")
    for item in items:
        if "sim" in item.keywords and not HAS_SIM:
            item.add_marker(skip)
