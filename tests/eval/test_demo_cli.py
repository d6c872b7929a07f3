"""``spr demo`` end to end, and the ``spr eval`` command line."""

from __future__ import annotations

import json
import stat
from pathlib import Path

import pytest

from spr_reference.cli import main


@pytest.mark.sim
@pytest.mark.slow
def test_demo_detects_the_drop_rewinds_and_recovers(tmp_path: Path) -> None:
    pytest.importorskip("rerun")
    from progress_monitor import iter_episodes
    from spr_reference.demo import run_demo

    report = run_demo(tmp_path, compare=False, every=4)
    run = report["with_monitor"]
    assert run["rewinds"] >= 1
    assert any("count_regression fired" in e for e in run["events"])
    assert any("fault drop_object fired" in e for e in run["events"])
    assert run["success"], run["events"]
    assert "return to initial position" in run["instructions"]
    for name in ("demo.rrd", "demo.gif", "demo.mp4", "demo_log.jsonl", "frame_rewind.png", "report.json"):
        assert (tmp_path / name).stat().st_size > 0
        assert str(tmp_path / name) in report["files"]
    # every output has the permissions of a file made the ordinary way (not mkstemp's 0600)
    outputs = ("demo.gif", "demo.mp4", "report.json")
    assert len({stat.S_IMODE((tmp_path / name).stat().st_mode) for name in outputs}) == 1
    assert json.loads((tmp_path / "report.json").read_text())["policy"] == report["policy"]
    (episode,) = iter_episodes([tmp_path / "demo_log.jsonl"])
    assert episode.success is True


def test_eval_cli_rejects_an_unknown_policy(caplog: pytest.LogCaptureFixture, tmp_path: Path) -> None:
    pytest.importorskip("robosuite")
    code = main(["eval", "--tasks", "lift", "--policies", "gpt", "--episodes", "1", "--out", str(tmp_path)])
    assert code == 2
    assert "unknown policy 'gpt'" in caplog.text


def test_eval_cli_rejects_an_unknown_task_in_one_short_line_and_writes_nothing(
    caplog: pytest.LogCaptureFixture, tmp_path: Path
) -> None:
    pytest.importorskip("robosuite")
    out = tmp_path / "results"
    assert main(["eval", "--tasks", "nosuchtask", "--episodes", "1", "--out", str(out)]) == 2
    (line,) = [r.getMessage() for r in caplog.records if r.levelname == "ERROR"]
    assert line.startswith("unknown task or suite 'nosuchtask': use lift, stack, '<suite>/<index>' or ")
    assert len(line) < 200 and "\n" not in line
    assert not out.exists()


def test_eval_cli_names_a_missing_checkpoint(caplog: pytest.LogCaptureFixture, tmp_path: Path) -> None:
    pytest.importorskip("robosuite")
    code = main(
        [
            "eval",
            "--tasks",
            "lift",
            "--policies",
            "baseline",
            "--checkpoints",
            str(tmp_path),
            "--out",
            str(tmp_path),
        ]
    )
    assert code == 2
    err = caplog.text
    assert "lift-baseline.safetensors, which does not exist" in err and "spr train" in err


def test_demo_and_eval_are_registered(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        main(["--help"])
    out = capsys.readouterr().out
    assert "eval" in out and "demo" in out


def test_the_printed_report_says_the_scenario_was_chosen_and_lists_every_file() -> None:
    from spr_reference.demo import RESULTS_NOTE, format_report

    rewind = "return to initial position"
    run = {"success": True, "success_step": 111, "steps": 111, "rewinds": 1, "counts": [2, 1, 2, 2],
           "instructions": ["t", "t", rewind, "t"], "events": ["step 31: fault"]}  # fmt: skip
    report = {"task": "lift", "instruction": "t", "init_state": 0, "policy": "p", "failure": "drop",
              "fault": {"trigger": {"on": "grasped", "delay": 3}, "duration": 25}, "with_monitor": run,
              "without_monitor": {**run, "success": False}, "files": ["o/demo.gif", "o/report.json"],
              "total_time_s": 1.0}  # fmt: skip
    lines = format_report(report).splitlines()
    assert "  remaining count per query: 21R2  (R = a query under the rewind instruction)" in lines
    assert "same episode without the monitor: FAILED after 111 steps" in lines
    assert f"note: {RESULTS_NOTE}" in lines and "docs/results.md" in RESULTS_NOTE
    assert "chosen to show a rewind that helps" in RESULTS_NOTE
    assert "wrote: o/demo.gif, o/report.json" in lines


def test_demo_refuses_a_bad_monitor_config_before_running(
    caplog: pytest.LogCaptureFixture, tmp_path: Path
) -> None:
    code = main(["demo", "--out", str(tmp_path / "d"), "--monitor-config", str(tmp_path / "missing.json")])
    assert code == 2
    assert "--monitor-config" in caplog.text and "cannot read config file" in caplog.text
    assert not (tmp_path / "d").exists()


def test_eval_cli_refuses_a_bad_monitor_config(caplog: pytest.LogCaptureFixture, tmp_path: Path) -> None:
    code = main(["eval", "--tasks", "lift", "--monitor-config", "spr=x.json", "--out", str(tmp_path)])
    assert code == 2 and "the name 'spr' must be letters" in caplog.text
