"""The core's examples run and show what they promise."""

from __future__ import annotations

import pathlib
import subprocess
import sys

EXAMPLES = pathlib.Path(__file__).resolve().parents[1] / "examples"


def run_example(name: str) -> str:
    result = subprocess.run(
        [sys.executable, str(EXAMPLES / name)], capture_output=True, text=True, check=False
    )
    assert result.returncode == 0, result.stderr
    return result.stdout


def test_monitor_loop_detects_both_anomalies_and_finishes():
    out = run_example("monitor_loop.py")
    assert "count_regression fired" in out
    assert "trajectory_stagnation fired" in out
    assert out.strip().endswith("2 rewinds")
    assert "task complete" in out
