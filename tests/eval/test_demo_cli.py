"""``spr demo`` end to end, and the ``spr eval`` command line."""

from __future__ import annotations

import json
import re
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


@pytest.mark.sim
@pytest.mark.slow
def test_libero_object_demo_rescues_the_drop_that_fails_without_the_monitor(tmp_path: Path) -> None:
    """The chosen LIBERO-Object scenario: the drop is detected, the rewind runs, the episode succeeds;
    the same episode without the monitor fails."""
    pytest.importorskip("rerun")
    pytest.importorskip("torch")
    from spr_reference.demo import run_demo

    report = run_demo(tmp_path, task="libero_object/2", every=8)
    run = report["with_monitor"]
    assert (report["task"], report["init_state"], report["chosen"]) == ("libero_object/2", 41, True)
    assert report["policy"] == "the shipped SPR checkpoint libero_object.safetensors"
    assert any("fault drop_object fired" in e for e in run["events"])
    assert any("count_regression fired" in e for e in run["events"])
    assert run["rewinds"] >= 1 and "return to initial position" in run["instructions"]
    assert run["success"], run["events"]
    assert not report["without_monitor"]["success"]
    assert (tmp_path / "frame_rewind.png").stat().st_size > 0


@pytest.mark.sim
@pytest.mark.slow
def test_libero_object_push_demo_is_rescued_by_the_empty_grasp_and_the_rewind_driven_home(
    tmp_path: Path,
) -> None:
    """The pushed arm closes on nothing: empty_grasp fires, the pose controller drives the arm home
    and the policy then succeeds; the same episode without the monitor never grasps."""
    pytest.importorskip("rerun")
    pytest.importorskip("torch")
    from spr_reference.demo import format_report, run_demo

    report = run_demo(tmp_path, task="libero_object/1", every=16)
    run = report["with_monitor"]
    assert (report["task"], report["init_state"], report["chosen"]) == ("libero_object/1", 42, True)
    assert report["policy"].endswith("rewinds driven to the start pose by a pose controller")
    assert any("fault push_arm fired" in e for e in run["events"])
    assert any("empty_grasp fired" in e for e in run["events"])
    assert run["rewinds"] >= 1 and run["success"], run["events"]
    assert not report["without_monitor"]["success"]
    assert "push_arm at step 20, force 60.0, duration 8" in format_report(report)


def test_the_push_demo_is_its_recorded_evaluation_episode() -> None:
    """Same state, seed, fault and monitor config as the recorded ``spr+cal_app_h8g+home`` row."""
    from progress_monitor import MonitorConfig
    from spr_reference.demo_scenarios import LIBERO_OBJECT_PUSH_DEMO as push
    from spr_reference.demo_scenarios import demo_setup
    from spr_reference.eval.episode import episode_seed

    assert demo_setup("libero_object/1") is push
    assert push.seed == episode_seed(0, "libero_object/1", "faults", 42)
    assert push.fault().kind == "push_arm" and push.home_rewind
    recorded = Path(__file__).resolve().parents[2] / "benchmarks/results/libero_object_home_faults"
    shipped = MonitorConfig.model_validate_json(Path(push.monitor_config).read_text())
    assert shipped == MonitorConfig.model_validate_json((recorded / "cal_app_h8g.json").read_text())
    rows = [json.loads(line) for line in (recorded / "episodes.jsonl").read_text().splitlines()]
    (row,) = [r for r in rows if r["job_id"].startswith("libero_object/1|faults|spr+cal_app_h8g+home|0042")]
    assert (row["seed"], row["init_state"], row["success"]) == (push.seed, push.init_state, True)
    assert row["success_step"] <= push.max_steps


def test_the_demo_scenarios_by_task() -> None:
    from spr_reference.demo_scenarios import CHECKPOINT_DEMO, LIBERO_OBJECT_DEMO, demo_setup
    from spr_reference.eval.episode import episode_seed

    assert demo_setup("lift") is CHECKPOINT_DEMO
    assert demo_setup("libero_object/2") is LIBERO_OBJECT_DEMO
    # the chosen LIBERO-Object scenario is episode 41 of `spr eval --suite drop`: same state, seed, limit
    assert LIBERO_OBJECT_DEMO.seed == episode_seed(0, "libero_object/2", "drop", 41)
    assert (LIBERO_OBJECT_DEMO.init_state, LIBERO_OBJECT_DEMO.max_steps) == (41, 280)
    assert (LIBERO_OBJECT_DEMO.trigger, LIBERO_OBJECT_DEMO.delay, LIBERO_OBJECT_DEMO.duration) == (
        "grasped", 3, 25)  # fmt: skip
    other = demo_setup("libero_object/5")
    assert (other.task, other.init_state, other.chosen) == ("libero_object/5", 41, False)
    assert other.seed == episode_seed(0, "libero_object/5", "drop", 41)
    assert other.monitor_config == "preset:paper"


@pytest.mark.parametrize("task", ["stack", "libero_object/x", "libero_spatial/0", "libero_object", ""])
def test_demo_refuses_an_unknown_task_before_running(
    task: str, caplog: pytest.LogCaptureFixture, tmp_path: Path
) -> None:
    message = (
        f"--task {task!r}: a demo runs on libero_object/1, libero_object/2, lift or libero_object/<index>"
    )
    assert main(["demo", "--task", task, "--out", str(tmp_path / "d")]) == 2
    assert message in caplog.text
    assert not (tmp_path / "d").exists()
    from spr_reference.demo_scenarios import demo_setup

    with pytest.raises(ValueError, match=re.escape(message)):
        demo_setup(task)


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
    from spr_reference.demo import RESULTS_NOTE, UNCHOSEN_NOTE, format_report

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
    unchosen = format_report({**report, "chosen": False}).splitlines()
    assert f"note: {UNCHOSEN_NOTE}" in unchosen and "not chosen" in UNCHOSEN_NOTE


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
