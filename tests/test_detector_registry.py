"""A new detector is one settings class plus one registry line: configurable from JSON, replayable and
calibratable from the command line. Also the calibrate command's --detectors, --grid and rewind warning."""

from __future__ import annotations

import json
import re
from typing import ClassVar, Literal

import pytest
from pydantic import Field

from progress_monitor import Anomaly, MonitorConfig, Plan, check_detector
from progress_monitor.detectors import DETECTORS, Axis, DetectorConfig, WindowDetector, register_detector
from progress_monitor.offline import RolloutLogWriter
from test_cli import log, run  # the synthetic log fixture and the in-process command line

__all__ = ["log"]  # a fixture, used by name


class HighCount(WindowDetector[int]):
    """Fires when the last ``window`` counts are all at least ``level``: only read() and judge()."""

    def __init__(self, window=2, *, level=3, on_missing="skip", enabled=True, name="high_count"):
        super().__init__(window, on_missing=on_missing, enabled=enabled, name=name)
        self.level = level

    def read(self, plan):
        return plan.count

    def judge(self, step):
        if self.history.full and min(self.history.values) >= self.level:
            return Anomaly(self.name, step, f"count >= {self.level}")
        return None


class HighCountConfig(DetectorConfig):
    type: Literal["high_count"] = "high_count"
    window: int = Field(2, ge=1)
    level: int = Field(3, ge=0)

    label: ClassVar[str] = "high"
    calibration: ClassVar[dict[str, Axis]] = {"level": Axis((1, 2, 3, 4), "high")}

    def build(self):
        return HighCount(self.window, level=self.level, enabled=self.enabled, name=self.detector_name)


@pytest.fixture
def registered():
    register_detector(HighCountConfig)
    yield
    del DETECTORS["high_count"]


def test_a_window_detector_needs_only_read_and_judge():
    check_detector(HighCount())
    det = HighCount()
    assert [det.update(i, Plan(count=c)) is not None for i, c in enumerate([3, 2, 3, 3])] == [
        False,
        False,
        False,
        True,
    ]


def test_a_registered_detector_is_configurable_from_json_replayable_and_calibratable(
    registered, log, tmp_path
):
    cfg = tmp_path / "high.json"
    cfg.write_text(
        json.dumps({"detectors": [{"type": "high_count", "level": 2}, {"type": "count_regression"}]})
    )
    assert MonitorConfig.from_file(cfg).detector("high_count").level == 2
    code, out, err = run("replay", log, "-c", cfg, "--per-detector", "--firings", "none", "--quiet")
    assert code == 0, err
    rows = [line.split(" | ")[0] for line in out.splitlines() if line.startswith("| high")]
    assert rows == ["| high", "| high:high", "| high:count"]
    chosen = tmp_path / "chosen.json"
    code, out, err = run(
        "calibrate", log, "--alpha", "0.2", "--detectors", "high_count", "--quiet", "--out", chosen
    )
    assert "| high_count" in out
    if code == 0:
        assert MonitorConfig.from_file(chosen).detectors[0].type == "high_count"
    else:
        assert code == 3 and "note: high_count:" in out
    with pytest.raises(ValueError, match=re.escape("detector type 'high_count' is already registered")):
        register_detector(type("Other", (HighCountConfig,), {}))


def test_a_detector_type_without_build_is_refused_clearly():
    class NoBuild(DetectorConfig):
        type: Literal["no_build"] = "no_build"

    with pytest.raises(TypeError, match=re.escape("NoBuild must define build()")):
        register_detector(NoBuild)
    assert "no_build" not in DETECTORS
    with pytest.raises(TypeError, match="abstract method build"):
        NoBuild()


def test_calibrate_detectors_and_grid(log, tmp_path):
    chosen = tmp_path / "c.json"
    code, out, err = run(
        "calibrate", log, "--alpha", "0.2", "--detectors", "trajectory_stagnation,progress_stall",
        "--grid", "trajectory_stagnation.tolerance=0,1", "--grid", "progress_stall.scale=2,1.5,1.2",
        "--quiet", "--out", chosen,
    )  # fmt: skip
    assert code == 0, err
    assert "2 detector(s), alpha/2 each" in out
    config = MonitorConfig.from_file(chosen)
    assert [d.type for d in config.detectors] == ["trajectory_stagnation", "progress_stall"]
    assert config.stagnation.tolerance in (0.0, 1.0)
    assert config.rewind == MonitorConfig.preset("paper").rewind  # from --base


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (
            ["--detectors", "stal"],
            "progress-monitor: error: --detectors: unknown detector type 'stal'; valid names:",
        ),
        (["--grid", "window=3"], "progress-monitor: error: grid: expected DETECTOR.PARAM=v1,v2,..."),
        (
            ["--grid", "trajectory_stagnation.windw=3"],
            "progress-monitor: error: trajectory_stagnation.windw: not a calibrated parameter",
        ),
    ],
)
def test_calibrate_usage_errors(log, argv, message):
    code, _, err = run("calibrate", log, "--alpha", "0.2", "--quiet", *argv)
    assert code == 2 and err.startswith(message), err


def test_calibrate_warns_when_the_logs_hold_rewinds(tmp_path):
    path = tmp_path / "monitored.jsonl"
    with RolloutLogWriter(path) as writer:
        for i in range(12):
            episode = f"ep{i}"
            writer.write_query(episode, "t", query=0, env_step=0, answer="The number of subtasks is 1.")
            decision = {"instruction": "t", "rewinding": False, "rewind_started": i == 0}
            writer.write_query(
                episode, "t", query=1, env_step=8, answer="The number of subtasks is 1.", decision=decision
            )
            writer.end_episode(episode, success=i % 4 != 0, length=16)
    _, _, err = run("calibrate", path, "--alpha", "0.5", "--holdout", "0")
    assert (
        "warning: 1 episode(s) contain rewinds of a recording monitor; calibrate on rollouts without" in err
    )
    _, _, err = run("calibrate", path, "--alpha", "0.5", "--holdout", "0", "--quiet")
    assert "warning" not in err
