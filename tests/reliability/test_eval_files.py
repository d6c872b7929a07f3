"""Items 7, 8 and 12 of issue 15: eval workers die with their parent, bad records never crash it."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from spr_reference.cli import main
from spr_reference.eval.run import load_records, record_problem

RECORD = {"job_id": "lift|nominal|spr|0000", "task": "lift", "suite": "nominal", "policy": "spr",
          "episode": 0, "status": "ok", "success": True, "steps": 30, "success_step": 30,
          "max_steps": 150, "rewinds": 0, "model_key": "k", "monitored": True}  # fmt: skip
PARTIAL = [
    b'{"job_id": "lift|nominal|spr|0001"}',
    b'{"job_id": "lift|nominal|spr|0002", "task": "lift", "suite": "nominal", "policy": "spr", '
    b'"episode": 2, "status": "ok"}',
    b"[1, 2]",
    b'"just a string"',
    b'{"job_id": 7}',
    b"\xff\xfe",
    b"[" * 50_000,
    b'{"job_id": "lift|nominal|spr|0003", "task": "lift", "sui',  # torn
]


@pytest.mark.parametrize("line", PARTIAL, ids=range(len(PARTIAL)))
def test_item12_a_partial_record_is_skipped_not_a_crash(tmp_path: Path, line: bytes) -> None:
    (tmp_path / "episodes.jsonl").write_bytes(json.dumps(RECORD).encode() + b"\n" + line + b"\n")
    assert [r["job_id"] for r in load_records(tmp_path)] == [RECORD["job_id"]]


def test_item12_record_problem_names_the_field() -> None:
    assert record_problem(RECORD) is None
    assert record_problem({**RECORD, "success": "yes"}) == "missing or mistyped field 'success'"
    assert record_problem({**RECORD, "success_step": None}) == "missing or mistyped field 'success_step'"
    assert record_problem({**RECORD, "status": "crashed", "success": None}) is None


def test_item12_report_only_survives_partial_records(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    out = tmp_path / "results"
    out.mkdir()
    lines = [json.dumps(RECORD).encode(), *PARTIAL]
    (out / "episodes.jsonl").write_bytes(b"\n".join(lines) + b"\n")
    argv = [
        "eval",
        "--tasks",
        "lift",
        "--policies",
        "spr",
        "--episodes",
        "1",
        "--out",
        str(out),
        "--report-only",
        "--quiet",
    ]
    assert main(argv) == 0
    assert "| lift | nominal | spr | 100.0 |" in (out / "results.md").read_text()
    assert f"{out / 'episodes.jsonl'}:2: skipped: missing or mistyped field 'task'" in caplog.text
    assert not list(out.glob(".*.tmp*"))  # the report was written atomically


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return Path(f"/proc/{pid}").exists() and "zombie" not in Path(f"/proc/{pid}/status").read_text().lower()


def _wait(condition: object, what: str, limit: float = 120.0) -> None:
    # Waits for an event, bounded so a broken build fails instead of hanging; no timing is asserted.
    deadline = time.monotonic() + limit
    while not condition():  # type: ignore[operator]
        assert time.monotonic() < deadline, what
        time.sleep(0.05)


PARENT = """
from spr_reference.eval.backends import _process
from reliability._workers import block
for record in _process(list(range(6)), 2, fn=block):
    pass
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_item7_killing_the_parent_kills_its_workers_and_the_resource_tracker(tmp_path: Path) -> None:
    tests = Path(__file__).resolve().parents[1]
    src = Path(__import__("spr_reference").__file__).resolve().parents[1]
    env = {
        **os.environ,
        "RELIABILITY_PIDS": str(tmp_path),
        "PYTHONPATH": os.pathsep.join([str(src), str(tests)]),
    }
    parent = subprocess.Popen([sys.executable, "-c", PARENT], env=env, stderr=subprocess.DEVNULL)
    try:
        _wait(lambda: len(list(tmp_path.glob("worker-*"))) == 2, "the two workers did not start")
        children = [
            int(p) for p in Path(f"/proc/{parent.pid}/task/{parent.pid}/children").read_text().split()
        ]
        workers = [int(p.name.split("-")[1]) for p in tmp_path.glob("worker-*")]
        assert set(workers) < set(children)  # the third child is the resource tracker
    finally:
        parent.send_signal(signal.SIGKILL)
        parent.wait()
    try:
        _wait(lambda: not any(_alive(pid) for pid in children), f"orphans left running: {children}")
    finally:  # on failure, end the orphans this test started
        for pid in filter(_alive, children):
            os.kill(pid, signal.SIGKILL)
