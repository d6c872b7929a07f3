"""The detection benchmark: episode selection, the measured rows and ROC curves, and its script."""

from __future__ import annotations

import itertools
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from progress_monitor import Plan
from progress_monitor.offline import Episode, QueryRecord, replay_episode
from progress_monitor.offline._benchmark import parse_states, run_benchmark, select_episodes
from progress_monitor.offline._synthetic import synthetic_episodes, write_synthetic_log

ROOT = Path(__file__).resolve().parents[1]
OPTIONS = dict(failures=("drop", "stuck", "stall"), flicker=0.5, confidence=True, init_states=50)


@pytest.fixture(scope="module")
def split():
    episodes = list(synthetic_episodes(150, seed=4, **OPTIONS))
    return (
        [e for e in episodes if e.extra["init_state"] < 40],
        [e for e in episodes if e.extra["init_state"] >= 40],
    )


@pytest.fixture(scope="module")
def bench(split):
    return run_benchmark(
        *split,
        alpha=0.2,
        detectors=("count_regression", "progress_stall", "count_confidence", "time_budget"),
        together=("count_regression", "progress_stall"),
    )


@pytest.mark.parametrize(
    ("text", "states"),
    [("3", {3}), ("0-2,7", {0, 1, 2, 7}), ("40-49", set(range(40, 50))), (" 1 , 2 ", {1, 2})],
)
def test_parse_states(text, states):
    assert parse_states(text) == states


def test_parse_states_names_bad_text():
    with pytest.raises(ValueError, match=re.escape("expected states like 0-39,45, actual value: '1-x'")):
        parse_states("1-x")


def episode(name, success, *, policy="spr+no-monitor", state=0, rewound=False):
    queries = (QueryRecord(0, 0, None, None, Plan(count=1), {"rewind_started": rewound}, False),)
    return Episode(name, "-", "rollout", "t", success, None, queries, {"policy": policy, "init_state": state})


def test_select_keeps_labelled_monitor_free_episodes_of_the_chosen_states_and_policy():
    eps = [
        episode("a", True),
        episode("b", None),
        episode("c", False, rewound=True),
        episode("d", True, policy="spr"),
        episode("e", False, state=45),
    ]
    kept, skipped = select_episodes(eps, states=frozenset({0}), policy="spr+no-monitor")
    assert [e.episode_id for e in kept] == ["a"]
    assert skipped == {
        "unlabelled": 1,
        "rewound by the recording monitor": 1,
        "policy is not spr+no-monitor": 1,
        "initial state not selected": 1,
    }


def test_rows_cover_presets_calibrated_detectors_together_and_baselines(bench, split):
    kinds = {r.name: r.kind for r in bench.rows}
    assert kinds == {
        "paper": "preset",
        "sprvla": "preset",
        "count_regression (calibrated)": "calibrated",
        "progress_stall (calibrated)": "calibrated",
        "count_confidence (calibrated)": "baseline",
        "time_budget (calibrated)": "baseline",
        "count + stall (calibrated together)": "calibrated together",
    }
    _, test = split
    assert bench.test_episodes == len(test) and bench.test_failures == sum(not e.success for e in test)


def test_each_row_is_what_replaying_its_config_on_the_test_set_gives(bench, split):
    _, test = split
    for row in bench.rows:
        if row.config is None:
            assert row.tpr is None and row.note
            continue
        firsts = [(e, replay_episode(e, {"c": row.config}).first("c")) for e in test]
        detected = [(e, f) for e, f in firsts if not e.success and f is not None]
        assert row.detected == len(detected)
        assert row.false_alarms == sum(1 for e, f in firsts if e.success and f is not None)
        assert row.tpr == pytest.approx(len(detected) / row.failures)
        if detected:
            assert row.first_query == pytest.approx(sum(f.index + 1 for _, f in detected) / len(detected))
            assert 0 < row.fraction <= 1


def test_roc_points_are_monotone_along_each_chain(bench):
    names = [c.name for c in bench.curves]
    assert names == ["count_regression", "progress_stall", "count_confidence", "time_budget"]
    for curve in bench.curves:
        for a, b in itertools.pairwise(curve.points):
            assert a[1] <= b[1] and a[2] <= b[2], curve.name
        assert 0 <= curve.auc <= 1


def test_the_markdown_table_and_json(bench):
    text = bench.markdown()
    assert text.startswith("Calibration: ")
    assert "| configuration | kind | TPR (failures detected) | FPR (false alarms) |" in text
    assert "| count + stall (calibrated together) | calibrated together |" in text
    assert json.loads(json.dumps(bench.to_dict()))["rows"][0]["name"] == "paper"


def test_logs_without_confidence_say_so(split):
    cal, test = split
    plain = [Episode(e.episode_id, e.source, e.format, e.task, e.success, e.length,
                     tuple(QueryRecord(q.query, q.env_step, None, None, Plan(count=q.plan.count), None, False)
                           for q in e.queries), e.extra) for e in test]  # fmt: skip
    result = run_benchmark(cal[:60], plain, detectors=("count_confidence",), together=())
    assert result.notes == (
        "the test logs hold no count confidence (Plan.count_confidence): its rows cannot fire",
    )


def run_script(*argv):
    return subprocess.run(
        [sys.executable, str(ROOT / "benchmarks/detection.py"), *map(str, argv)],
        capture_output=True,
        text=True,
        check=False,
    )


def test_the_script_writes_the_table_the_figure_and_the_json_and_does_not_overwrite(tmp_path):
    pytest.importorskip("matplotlib")
    log = write_synthetic_log(tmp_path / "all.jsonl", 100, seed=5, **OPTIONS)
    argv = ["--calibration", log, "--calibration-states", "0-39", "--test", log, "--test-states", "40-49"]
    argv += [
        "--detectors",
        "progress_stall,time_budget",
        "--together",
        "",
        "--alpha",
        "0.2",
        "--out",
        tmp_path / "o",
    ]
    result = run_script(*argv)
    assert result.returncode == 0, result.stderr
    assert "| progress_stall (calibrated) | calibrated |" in result.stdout
    assert "Regenerate: `python benchmarks/detection.py --calibration" in result.stdout
    assert (tmp_path / "o/detection.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert json.loads((tmp_path / "o/detection.json").read_text())["command"].startswith("python benchmarks/")
    again = run_script(*argv)
    assert again.returncode == 2 and "already holds a benchmark; pass --force to replace it" in again.stderr
    assert run_script(*argv, "--force").returncode == 0


def test_the_script_refuses_sets_without_failures(tmp_path):
    log = write_synthetic_log(tmp_path / "ok.jsonl", 10, seed=1, failure_rate=0.0)
    result = run_script("--calibration", log, "--test", log)
    assert result.returncode == 1 and "no usable calibration episode (with failures)" in result.stderr
