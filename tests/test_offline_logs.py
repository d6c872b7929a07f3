"""Rollout logs: the writer's atomicity and checks, both readers, format detection, bad input."""

from __future__ import annotations

import contextlib
import json
import re
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from progress_monitor import MonitorConfig, Plan, Point, ProgressMonitor, StateError, Subtask, format_plan
from progress_monitor.offline import (
    ROLLOUT_FORMAT,
    LogFormatError,
    PartialRecordError,
    RolloutLogWriter,
    detect_format,
    expand_sources,
    iter_episodes,
)
from strategies import answer_texts, plans

TASK = "put the bowl on the plate"
PLAN = Plan(
    count=2,
    subtasks=(Subtask("pick up the bowl", Point(82, 146)), Subtask("place it", Point(178, 89))),
    trajectory=(Point(128, 68), Point(92, 109)),
)


def lines(path):
    return [json.loads(line) for line in path.read_text().splitlines()]


def test_writer_round_trip_keeps_every_field(tmp_path):
    path = tmp_path / "log.jsonl"
    monitor = ProgressMonitor(MonitorConfig.preset("paper"))
    monitor.reset(TASK)
    decision = monitor.step(PLAN)
    with RolloutLogWriter(path, meta={"seed": 3}) as log:
        log.write_query(
            "ep1", TASK, query=0, env_step=0, answer=format_plan(PLAN), plan=PLAN, decision=decision
        )
        log.write_query(
            "ep1", TASK, query=1, env_step=8, answer=None, instruction="return to initial position"
        )
        log.end_episode("ep1", success=True, length=120, seed=7)
        log.end_episode("ep2", success=False, length=5, task="another task")
    header, *_ = lines(path)
    assert header == {"type": "header", "format": ROLLOUT_FORMAT, "version": 1, "meta": {"seed": 3}}
    first, second = iter_episodes([path])
    assert (first.episode_id, first.task, first.success, first.length, first.extra) == (
        "ep1",
        TASK,
        True,
        120,
        {"seed": 7},
    )
    q0, q1 = first.queries
    assert q0.plan == PLAN and q0.answer == format_plan(PLAN) and q0.decision == decision.to_event()
    assert (q0.env_step, q0.rewinding, q0.line) == (0, False, 2)
    assert q1.rewinding and q1.answer is None and q1.plan is None
    assert (second.episode_id, second.task, second.success, second.queries) == (
        "ep2",
        "another task",
        False,
        (),
    )


def test_writer_is_atomic_and_drops_unfinished_episodes(tmp_path):
    path = tmp_path / "log.jsonl"
    log = RolloutLogWriter(path)
    log.write_query("ep1", TASK, query=0, env_step=0, answer="x")
    log.end_episode("ep1", success=True, length=1)
    log.write_query("ep2", TASK, query=0, env_step=0, answer="y")
    assert not path.exists()  # nothing visible until close
    log.close()
    log.close()  # idempotent
    assert [e.episode_id for e in iter_episodes([path])] == ["ep1"]
    assert [p.name for p in tmp_path.iterdir()] == ["log.jsonl"]


def test_writer_keeps_ended_episodes_when_the_block_raises(tmp_path):
    path = tmp_path / "log.jsonl"

    def simulate():
        with RolloutLogWriter(path) as log:
            log.write_query("ep1", TASK, query=0, env_step=0, answer="x")
            log.end_episode("ep1", success=False, length=1)
            log.write_query("ep2", TASK, query=0, env_step=0, answer="y")
            raise RuntimeError("sim crashed")

    with pytest.raises(RuntimeError, match="sim crashed"):
        simulate()
    assert [e.episode_id for e in iter_episodes([path])] == ["ep1"]


def test_abort_leaves_the_old_log(tmp_path):
    path = tmp_path / "log.jsonl"
    path.write_text("old")
    log = RolloutLogWriter(path)
    log.end_episode("ep", success=True, length=0, task=TASK)
    log.abort()
    assert path.read_text() == "old" and len(list(tmp_path.iterdir())) == 1


@pytest.mark.parametrize(
    ("calls", "message"),
    [
        (
            [("q", "ep1", 0), ("q", "ep2", 0)],
            "end_episode('ep1') must come before the queries of episode 'ep2'",
        ),
        (
            [("q", "ep1", 3), ("q", "ep1", 3)],
            "query must be an integer above the previous query (3), actual value: 3",
        ),
        ([("q", "ep1", 0), ("e", "ep2", 0)], "episode 'ep1' is open; cannot end episode 'ep2'"),
        ([("e", "ep1", 0)], "episode 'ep1' has no query: give its task to end_episode"),
    ],
)
def test_writer_rejects_out_of_order_calls(tmp_path, calls, message):
    def play(log):
        for kind, episode, query in calls:
            if kind == "q":
                log.write_query(episode, TASK, query=query, env_step=None, answer=None)
            else:
                log.end_episode(episode, success=True, length=1)

    with RolloutLogWriter(tmp_path / "log.jsonl") as log, pytest.raises(StateError, match=re.escape(message)):
        play(log)


def test_writer_closed(tmp_path):
    log = RolloutLogWriter(tmp_path / "log.jsonl")
    log.close()
    with pytest.raises(StateError, match="is closed"):
        log.write_query("ep", TASK, query=0, env_step=0, answer=None)


def spr_frames(counts, *, done_at=None, reset=()):
    return [
        {
            "timestep": 8 * i,
            "subtask_count": c,
            "trajectory": [[10 + i, 20]],
            "subtask_points": [[82, 146]],
            "reset_mode": i in reset,
            "reset_counter": 0,
            "action": [0.0] * 7,
            "done": i == done_at,
        }
        for i, c in enumerate(counts)
    ]


@pytest.mark.parametrize("layout", ["array", "object", "jsonl"])
def test_spr_layouts(tmp_path, layout):
    frames = spr_frames([2, 2, 1], done_at=2)
    path = tmp_path / "task3_ep7.json"
    if layout == "array":
        path.write_text(json.dumps(frames, indent=1))
    elif layout == "object":
        path.write_text(json.dumps({"task": TASK, "frames": frames}, indent=2))
    else:
        path.write_text("\n".join(json.dumps(f) for f in frames))
    assert detect_format(path) == "spr"
    (episode,) = iter_episodes([path])
    assert episode.format == "spr" and episode.success is True and episode.length == 17
    assert episode.episode_id == (tmp_path / "task3_ep7").as_posix()
    assert [q.plan.count for q in episode.queries] == [2, 2, 1]
    assert [q.env_step for q in episode.queries] == [0, 8, 16]
    assert episode.queries[0].plan.next_point == Point(82, 146)
    assert episode.task == (TASK if layout == "object" else None)


def test_spr_labels_rewinds_failed_queries_and_float_coordinates(tmp_path):
    frames = spr_frames([2, 2, 3, 3, 2, 2], reset=(2, 3))
    frames[0]["trajectory"] = [[10.0, 20.0]]
    frames.insert(1, {"timestep": 4, "subtask_count": None, "trajectory": None, "done": False})
    path = tmp_path / "ep.json"
    path.write_text(json.dumps(frames))
    (episode,) = iter_episodes([path])
    assert episode.success is False  # done never true
    # the all-null frame is a failed model call: a query without a reading (the public loop logs one)
    assert len(episode.queries) == 7 and episode.queries[1].plan is None
    # reset_mode is one query ahead: query q was answered under the rewind prompt when the frames of
    # query q - 1 carry reset_mode true
    assert [q.rewinding for q in episode.queries] == [False, False, False, False, True, True, False]
    assert episode.queries[0].plan.trajectory == (Point(10, 20),)
    assert episode.extra["frames_per_query"] == 1 and episode.extra["frames_per_query_source"] == "inferred"
    (labelled,) = iter_episodes([path], labels={"ep": True})
    assert labelled.success is True


def test_detect_format_table(tmp_path):
    cases = {
        "ours.jsonl": '{"type": "header", "format": "progress-monitor/rollout", "version": 1}\n',
        "frames.jsonl": '{"timestep": 0, "subtask_count": 1, "trajectory": null}\n',
        "array.json": "\n  [{}]",
        "pretty.json": '{\n  "frames": []\n}',
    }
    expected = {"ours.jsonl": "rollout", "frames.jsonl": "spr", "array.json": "spr", "pretty.json": "spr"}
    for name, text in cases.items():
        (tmp_path / name).write_text(text)
        assert detect_format(tmp_path / name) == expected[name], name
    (tmp_path / "empty.json").write_text("  \n")
    with pytest.raises(LogFormatError, match=re.escape(f"{tmp_path / 'empty.json'}: the file is empty")):
        detect_format(tmp_path / "empty.json")
    (tmp_path / "other.jsonl").write_text('{"foo": 1}\n')
    with pytest.raises(LogFormatError, match=re.escape("other.jsonl:1: neither a rollout log record")):
        detect_format(tmp_path / "other.jsonl")


def test_expand_sources(tmp_path):
    (tmp_path / "a").mkdir()
    for name in ("a/1.jsonl", "a/2.json", "a/notes.txt", "b.jsonl"):
        (tmp_path / name).write_text("{}")
    found = list(expand_sources([tmp_path / "a", str(tmp_path / "*.jsonl"), tmp_path / "b.jsonl"]))
    assert [p.relative_to(tmp_path).as_posix() for p in found] == ["a/1.jsonl", "a/2.json", "b.jsonl"]
    with pytest.raises(FileNotFoundError, match=re.escape("no log file matches")):
        list(expand_sources([tmp_path / "missing*.jsonl"]))


def write_lines(path, records):
    path.write_text("\n".join(r if isinstance(r, str) else json.dumps(r) for r in records) + "\n")


def query(i, episode="ep1", **extra):
    return {
        "type": "query",
        "episode": episode,
        "task": TASK,
        "query": i,
        "env_step": i,
        "instruction": TASK,
        "answer": format_plan(Plan(count=2)),
        "plan": None,
        "decision": None,
        **extra,
    }


def test_corrupt_lines_name_file_and_line_and_reading_goes_on(tmp_path):
    path = tmp_path / "log.jsonl"
    write_lines(
        path,
        [
            {"type": "header", "format": ROLLOUT_FORMAT, "version": 1},
            query(0),
            '{"type": "query", "episode": "ep1", "qu',
            {"type": "query", "task": TASK},
            query(2, plan={"count": 999}),
            query(3, env_step="late"),
            "[1, 2]",
            {"type": "bogus"},
            query(4),
            {"type": "episode", "episode": "ep1", "success": True, "length": 10},
        ],
    )
    with pytest.raises(
        LogFormatError, match=re.escape(f"{path}:3: not valid JSON at column 37: Unterminated string")
    ):
        list(iter_episodes([path]))
    errors = []
    (episode,) = iter_episodes([path], on_error=errors.append)
    assert [q.query for q in episode.queries] == [0, 2, 4]  # the bad plan's query stays, without a plan
    assert episode.queries[1].plan is None
    assert [(e.line, e.detail.split(":")[0]) for e in errors] == [
        (3, "not valid JSON at column 37"),
        (4, "query record"),
        (5, "field 'plan' is not a valid plan"),
        (6, "query record"),
        (7, "a record must be a JSON object, actual value"),
        (8, "field 'type' must be 'header', 'query' or 'episode', actual value"),
    ]
    assert errors[1].detail == "query record: missing fields: 'episode', 'query'"
    assert errors[3].detail == "query record: field 'env_step' must be int or null, actual value: 'late'"


def test_missing_spr_fields_are_named(tmp_path):
    path = tmp_path / "ep.json"
    path.write_text(json.dumps([{"timestep": 0, "subtask_count": 1, "trajectory": None}, {"timestep": 1}]))
    errors = []
    (episode,) = iter_episodes([path], on_error=errors.append)
    assert [str(e) for e in errors] == [f"{path}: frame 1: missing fields: 'subtask_count', 'trajectory'"]
    assert len(episode.queries) == 1


def test_a_bad_spr_field_keeps_the_others(tmp_path):
    path = tmp_path / "ep.json"
    path.write_text(json.dumps([{"timestep": 0, "subtask_count": 1, "trajectory": [[300, 2]]}]))
    errors = []
    (episode,) = iter_episodes([path], on_error=errors.append)
    assert episode.queries[0].plan.count == 1 and episode.queries[0].plan.trajectory is None
    assert [str(e) for e in errors] == [
        f"{path}: frame 0: trajectory: trajectory[0].x must be in [0, 255], actual value: 300 (kept: count)"
    ]
    assert isinstance(errors[0], PartialRecordError)


def test_truncated_episode_is_reported_and_yielded(tmp_path):
    path = tmp_path / "log.jsonl"
    write_lines(path, [query(0), query(1), query(0, episode="ep2")])
    errors = []
    episodes = list(iter_episodes([path], on_error=errors.append))
    assert [(e.episode_id, e.success, len(e.queries)) for e in episodes] == [
        ("ep1", None, 2),
        ("ep2", None, 1),
    ]
    assert [e.detail for e in errors] == [
        "episode 'ep1' has no episode record",
        "the file ends inside episode 'ep2' (no episode record)",
    ]


def test_reader_streams_one_episode_at_a_time(tmp_path):
    # A corrupt last line is only met when reading gets there: the first episode comes out first.
    path = tmp_path / "log.jsonl"
    write_lines(path, [query(0), {"type": "episode", "episode": "ep1", "success": True, "length": 1}, "{bad"])
    episodes = iter_episodes([path])
    assert next(episodes).episode_id == "ep1"
    with pytest.raises(LogFormatError, match=":3: not valid JSON at column 2"):
        next(episodes)


def test_query_every_is_checked():
    message = "query_every must be an integer >= 1 or None, actual value: 0"
    with pytest.raises(ValueError, match=re.escape(message)):
        list(iter_episodes([], query_every=0))


def test_writer_takes_the_instruction_from_the_previous_decision(tmp_path):
    path = tmp_path / "log.jsonl"
    monitor = ProgressMonitor(MonitorConfig.preset("paper"))
    monitor.reset(TASK)
    with RolloutLogWriter(path) as log:
        for q, count in enumerate([1, 2, 2, 5, 5, 5, 1]):
            log.write_query(
                "ep", TASK, query=q, env_step=q, answer=None, decision=monitor.step(Plan(count=count))
            )
        log.end_episode("ep", success=False, length=7)
    (episode,) = iter_episodes([path])
    assert [q.rewinding for q in episode.queries] == [False, False, False, True, True, True, False]
    assert episode.queries[3].instruction == "return to initial position"


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.tuples(plans(), st.one_of(st.none(), answer_texts())), max_size=6), st.booleans())
def test_writer_reader_round_trip_for_any_plans_and_answers(records, success):
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "log.jsonl"
        with RolloutLogWriter(path) as log:
            for q, (plan, text) in enumerate(records):
                log.write_query("ep", TASK, query=q, env_step=None, answer=text, plan=plan)
            log.end_episode("ep", success=success, length=len(records), task=TASK)
        (episode,) = iter_episodes([path])
    assert [(q.plan, q.answer) for q in episode.queries] == records
    assert episode.success is success


json_fragments = st.sampled_from(
    [
        '{"type": "query"',
        '{"type": "episode", "episode": "e"}',
        "[",
        "]",
        "{",
        "}",
        '"timestep"',
        ":",
        ",",
        "null",
        "1",
        '"query": 2',
        '"episode": "e"',
        "\\",
    ]
)


@settings(max_examples=150, deadline=None)
@given(
    st.lists(st.one_of(st.text(max_size=30), st.lists(json_fragments, max_size=8).map("".join)), max_size=8)
)
def test_any_file_content_gives_log_format_errors_only(lines):
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "log.jsonl"
        path.write_text("\n".join(lines), encoding="utf-8")
        errors = []
        list(iter_episodes([path], on_error=errors.append))  # never raises
        assert all(isinstance(e, LogFormatError) and e.path == str(path) for e in errors)
        with contextlib.suppress(LogFormatError):  # strict reading raises this and nothing else
            list(iter_episodes([path]))


def test_undecodable_bytes_are_a_log_format_error(tmp_path):
    path = tmp_path / "log.jsonl"
    good = (
        json.dumps(query(0))
        + "\n"
        + json.dumps({"type": "episode", "episode": "ep1", "success": True})
        + "\n"
    )
    path.write_bytes(good.encode() + b"x" * 10000 + b"\xff\xfe\n")
    errors = []
    episodes = list(iter_episodes([path], on_error=errors.append))
    assert [e.episode_id for e in episodes] == ["ep1"]
    assert [(e.line, e.detail) for e in errors] == [(3, "not valid UTF-8 at byte 10000")]
