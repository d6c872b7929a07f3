"""The report files: Markdown, CSV, JSON and the success-vs-length plot."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from spr_reference.eval.report import write_report

pytest.importorskip("matplotlib")


def _records() -> list[dict]:
    out = []
    for policy, monitored in (("spr", True), ("no-rewind", False)):
        for suite in ("nominal", "drop"):
            for ep in range(3):
                win = not (suite == "drop" and ep == 0 and not monitored)
                out.append(
                    {
                        "job_id": f"lift|{suite}|{policy}|{ep}",
                        "task": "lift",
                        "suite": suite,
                        "policy": policy,
                        "episode": ep,
                        "status": "ok",
                        "success": win,
                        "success_step": 50 + ep if win else None,
                        "max_steps": 150,
                        "rewinds": int(monitored and suite == "drop" and ep == 0),
                        "recovered": monitored and suite == "drop" and ep == 0,
                        "monitored": monitored,
                        "model_key": "lift.safetensors",
                        "resolved": policy,
                    }
                )
    out.append(
        {
            "job_id": "lift|drop|spr|3",
            "task": "lift",
            "suite": "drop",
            "policy": "spr",
            "episode": 3,
            "status": "crashed",
            "error": "RuntimeError: boom",
        }
    )
    return out


def test_report_files(tmp_path: Path) -> None:
    paths = write_report(_records(), tmp_path, command="spr eval --tasks lift")
    text = paths["markdown"].read_text()
    assert "Command: `spr eval --tasks lift`" in text
    assert "| lift | drop | no-rewind | 66.7 |" in text
    assert "| drop | spr | 3 | 0.33 | 1 | 1 | 3 | 0 | 1 | 0 |" in text  # rescued by the rewind
    assert "`lift|drop|spr|3`: RuntimeError: boom" in text
    rows = list(csv.DictReader(paths["csv"].open()))
    assert {r["policy"] for r in rows} == {"spr", "no-rewind"}
    summary = json.loads(paths["json"].read_text())
    assert summary["crashed"] == [{"job_id": "lift|drop|spr|3", "error": "RuntimeError: boom"}]
    assert summary["success_vs_length"]["limits"][-1] == 150
    by_suite = summary["success_vs_length"]["by_suite"]
    assert next(iter(by_suite)) == "nominal" and set(by_suite) == {r["suite"] for r in _records()}
    assert paths["plot"].read_bytes()[:4] == b"\x89PNG"


def test_every_report_file_renders_the_one_summary(tmp_path: Path) -> None:
    """results.json is the summary; the Markdown and the CSV show its numbers, nothing recomputed."""
    from spr_reference.eval.stats import summarize

    records = _records()
    paths = write_report(records, tmp_path, command="spr eval --tasks lift")
    summary = summarize(records, command="spr eval --tasks lift")
    assert json.loads(paths["json"].read_text()) == json.loads(json.dumps(summary))
    with paths["csv"].open(newline="") as f:
        rows = list(csv.DictReader(f))
    assert [(r["suite"], r["policy"], r["successes"]) for r in rows] == [
        (r["suite"], r["policy"], str(r["successes"])) for r in summary["success"]
    ]
    text = paths["markdown"].read_text()
    assert text.startswith("# Evaluation results\n\nCommand: `spr eval --tasks lift`\n\n## Success rate")
    for crashed in summary["crashed"]:
        assert f"- `{crashed['job_id']}`: {crashed['error']}" in text
    assert next(iter(summary["success_vs_length"]["by_suite"])) == "nominal"


def test_a_run_without_finished_episodes_has_no_curve_and_no_plot(tmp_path: Path) -> None:
    records = [r for r in _records() if r["status"] != "ok"]
    paths = write_report(records, tmp_path)
    summary = json.loads(paths["json"].read_text())
    assert summary["success_vs_length"] == {"limits": [], "rates": {}, "by_suite": {}}
    assert not paths["plot"].exists()
