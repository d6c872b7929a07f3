"""benchmarks/record_fit.py refuses malformed flags and empty groups with messages naming them."""

from __future__ import annotations

import re
import types
from pathlib import Path

import pytest


@pytest.fixture(scope="module")
def record_fit(benchmark_script) -> types.ModuleType:
    return benchmark_script("record_fit")


@pytest.mark.parametrize("value", ["shipped", "=a.safetensors", "shipped=", ""])
def test_a_flag_without_name_and_value_is_refused(record_fit: types.ModuleType, value: str) -> None:
    message = f"--checkpoint must be NAME=VALUE, actual value: {value!r}"
    with pytest.raises(SystemExit, match=re.escape(message)):
        record_fit._pairs([value], "--checkpoint")


def test_names_and_values_split_at_the_first_equals_sign(record_fit: types.ModuleType) -> None:
    assert record_fit._pairs(["a=x=y", "b=*_drop"], "--group") == [("a", "x=y"), ("b", "*_drop")]


def test_a_group_matching_no_records_folder_is_refused(record_fit: types.ModuleType, tmp_path: Path) -> None:
    (tmp_path / "file_drop").write_text("not a folder")
    pattern = str(tmp_path / "*_drop")
    with pytest.raises(SystemExit, match=re.escape(f"no records folder matches {pattern!r}")):
        record_fit._records(pattern, 40, 0)
