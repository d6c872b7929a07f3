"""The ``progress-monitor`` command: exit codes, messages, outputs."""

from __future__ import annotations

import io
import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from progress_monitor import MonitorConfig
from progress_monitor.cli import main
from progress_monitor.offline._synthetic import write_synthetic_log


@pytest.fixture(scope="module")
def log(tmp_path_factory):
    return write_synthetic_log(tmp_path_factory.mktemp("logs") / "rollouts.jsonl", 120, seed=2)


def run(*argv):
    out, err = io.StringIO(), io.StringIO()
    code = main([str(a) for a in argv], stdout=out, stderr=err)
    return code, out.getvalue(), err.getvalue()


def test_replay_prints_firings_and_a_table(log, tmp_path):
    report = tmp_path / "m.json"
    code, out, err = run("replay", log, "-c", "preset:paper", "-c", "preset:sprvla", "--json", report)
    assert code == 0, err
    lines = out.splitlines()
    assert any(" [paper] fired at query " in line for line in lines)
    assert "| config | episodes | successes | failures | precision | recall |" in out
    assert any(line.startswith("| paper | 120 |") for line in lines)
    assert re.fullmatch(r"replay: 120 episodes in \d+\.\d s\n", err), err  # one line, however long it ran
    data = json.loads(report.read_text())
    assert [m["config"] for m in data["metrics"]] == ["paper", "sprvla"] and data["bad_records"] == 0


def test_replay_plot(log, tmp_path):
    pytest.importorskip("matplotlib")
    png = tmp_path / "t.png"
    code, out, _ = run("replay", log, "--plot", png, "--plot-episodes", "3", "--firings", "none", "--quiet")
    assert code == 0 and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert f"timeline written to {png}" in out


def test_calibrate_writes_a_config_that_replay_accepts(log, tmp_path):
    cfg, report = tmp_path / "cfg.json", tmp_path / "report.json"
    code, out, err = run(
        "calibrate",
        log,
        "--alpha",
        "0.2",
        "--seed",
        "4",
        "--holdout",
        "0.25",
        "--out",
        cfg,
        "--json",
        report,
        "--quiet",
    )
    assert code == 0, err
    assert "calibration: alpha=0.2" in out and "seed=4" in out and "held-out test split" in out
    assert MonitorConfig.from_file(cfg) == MonitorConfig.model_validate(
        json.loads(report.read_text())["chosen"]["config"]
    )
    code, out, _ = run("replay", log, "--config", cfg, "--quiet", "--firings", "none")
    assert code == 0 and "| cfg | 120 |" in out


def test_calibrate_infeasible_exits_3(log, tmp_path):
    code, out, err = run("calibrate", log, "--alpha", "0.001", "--quiet", "--out", tmp_path / "cfg.json")
    assert code == 3
    assert "note: " in out and "are too few for alpha=0.001" in out
    assert err == "error: no configuration keeps false alarms within alpha; nothing written\n"
    assert not (tmp_path / "cfg.json").exists()


def test_bad_records_warn_and_go_on_or_stop_with_strict(log, tmp_path):
    bad = tmp_path / "bad.jsonl"
    shutil.copy(log, bad)
    with bad.open("a") as f:
        f.write('{"type": "query", "episode": "x"\n')
    code, _, err = run("replay", bad, "--firings", "none")
    assert code == 0
    assert (
        f"warning: {bad}:" in err
        and "not valid JSON at column 33" in err
        and "1 bad record(s) skipped" in err
    )
    code, _, err = run("replay", bad, "--strict", "--firings", "none")
    assert code == 1 and f"progress-monitor: error: {bad}:" in err


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["replay", "nowhere/*.jsonl"], "progress-monitor: error: no log file matches 'nowhere/*.jsonl'\n"),
        (
            ["replay", "{log}", "-c", "nope.json"],
            "progress-monitor: error: bad config 'nope.json': path: cannot read config file: "
            "No such file or directory, actual value: 'nope.json'\n",
        ),
        (
            ["replay", "{log}", "--labels", "missing.json"],
            "progress-monitor: error: cannot read labels file 'missing.json': No such file or directory\n",
        ),
        (
            ["replay", "{log}", "--query-every", "0"],
            "progress-monitor: error: --query-every must be >= 1, actual value: 0\n",
        ),
        (
            ["calibrate", "{log}", "--alpha", "2"],
            "progress-monitor: error: alpha: must be in (0, 1), actual value: 2.0\n",
        ),
    ],
)
def test_usage_errors_exit_2(log, argv, message):
    code, _, err = run(*[a.format(log=log) for a in argv], "--quiet")
    assert (code, err) == (2, message)


def test_argparse_errors_exit_2(capsys):
    assert main(["calibrate", "x.jsonl"]) == 2
    assert "the following arguments are required: --alpha" in capsys.readouterr().err
    assert main(["calibrate", "x.jsonl", "--alpha", "0.1", "--count-windows", "3,a"]) == 2
    assert "expected comma-separated integers, actual value: '3,a'" in capsys.readouterr().err


def test_no_episodes_exits_1(tmp_path):
    (tmp_path / "empty.jsonl").write_text(
        '{"type": "header", "format": "progress-monitor/rollout", "version": 1}\n'
    )
    code, _, err = run("replay", tmp_path, "--quiet")
    assert (code, err) == (1, f"progress-monitor: error: no episode found in {tmp_path}\n")


def test_labels_for_spr_logs(tmp_path):
    frames = [{"timestep": i, "subtask_count": c, "trajectory": None} for i, c in enumerate([1, 2, 2])]
    (tmp_path / "ep1.json").write_text(json.dumps(frames))
    labels = tmp_path / "labels.json"
    labels.write_text('{"ep1": false}')
    code, out, _ = run("replay", tmp_path / "ep1.json", "--labels", labels, "--quiet")
    assert code == 0 and "| paper | 1 | 0 | 1 | 1.000 | 1.000 | - | 3.0 | 0.0 |" in out
    labels.write_text('{"ep1": "yes"}')
    code, _, err = run("replay", tmp_path / "ep1.json", "--labels", labels, "--quiet")
    assert code == 2 and "labels must be a JSON object of episode id -> true/false" in err


def test_console_script_is_installed(log):
    exe = shutil.which("progress-monitor", path=str(Path(sys.executable).parent))
    if exe is None:
        pytest.skip("the console script is not on PATH")
    result = subprocess.run(
        [exe, "replay", str(log), "--quiet", "--firings", "none"], capture_output=True, text=True, check=False
    )
    assert result.returncode == 0 and "| paper | 120 |" in result.stdout


def test_per_detector_rows(log):
    code, out, _ = run("replay", log, "--per-detector", "--firings", "none", "--quiet")
    assert code == 0
    rows = [line.split(" | ")[0] for line in out.splitlines() if line.startswith("| paper")]
    assert rows == ["| paper", "| paper:count", "| paper:stagnation"]


def test_plot_without_matplotlib_says_what_to_install(log, tmp_path):
    code = f"""
import importlib.abc, sys
class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split('.')[0] == 'matplotlib':
            raise ImportError('blocked: ' + name)
sys.meta_path.insert(0, Block())
from progress_monitor.cli import main
png = {str(tmp_path / "t.png")!r}
sys.exit(main(['replay', {str(log)!r}, '--plot', png, '--quiet', '--firings', 'none']))
"""
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert result.returncode == 1
    assert result.stderr == (
        'progress-monitor: error: plotting needs matplotlib: pip install -e ".[plot]" '
        "(from a progress-monitor clone)\n"
    )


class FakeTty(io.StringIO):
    def isatty(self):
        return True


class FakeClock:
    """A clock the test moves by hand: no test waits on or reads the real time."""

    def __init__(self):
        self.now = 100.0

    def __call__(self):
        return self.now


def test_progress_redraws_on_a_terminal_at_most_every_interval():
    from progress_monitor.offline import Progress

    clock, tty = FakeClock(), FakeTty()
    p = Progress("replay", stream=tty, interval=0.5, clock=clock)
    p.update()  # no time has passed: nothing drawn yet
    assert tty.getvalue() == ""
    clock.now += 0.5
    p.update(2)
    assert tty.getvalue() == "\rreplay: 3 episodes in 0.5 s"
    clock.now += 0.25
    p.update()  # within the interval: not redrawn
    assert tty.getvalue() == "\rreplay: 3 episodes in 0.5 s"
    clock.now += 1.0
    p.close()
    assert tty.getvalue() == "\rreplay: 3 episodes in 0.5 s\rreplay: 4 episodes in 1.8 s\n"


@pytest.mark.parametrize("seconds", [0.0, 0.4, 0.6, 3600.0])
def test_progress_elsewhere_writes_only_the_final_line_however_long_the_run(seconds):
    from progress_monitor.offline import Progress

    clock, plain = FakeClock(), io.StringIO()
    p = Progress("calibrate", stream=plain, interval=0.5, clock=clock)
    for _ in range(3):
        clock.now += seconds
        p.update()
    assert plain.getvalue() == ""
    p.close()
    assert plain.getvalue() == f"calibrate: 3 episodes in {3 * seconds:.1f} s\n"


@pytest.mark.parametrize("stream", [io.StringIO(), FakeTty()], ids=["pipe", "terminal"])
def test_progress_disabled_writes_nothing(stream):
    from progress_monitor.offline import Progress

    p = Progress("x", stream=stream, enabled=False, interval=0.0)
    p.update()
    p.close()
    assert stream.getvalue() == ""
