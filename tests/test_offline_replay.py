"""Replay (both formats, through the writer), its agreement with the live monitor, and the metrics."""

from __future__ import annotations

import itertools
import json
import random

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from progress_monitor import CountRegression, MonitorConfig, Plan, Point, ProgressMonitor, format_plan
from progress_monitor.offline import (
    Episode,
    MetricsAccumulator,
    QueryRecord,
    RolloutLogWriter,
    iter_episodes,
    markdown_table,
    read_plan,
    replay,
    replay_episode,
)
from progress_monitor.offline._synthetic import synthetic_episode, synthetic_episodes

TASK = "put the bowl on the plate"
PAPER = MonitorConfig.preset("paper")
SPRVLA = MonitorConfig.preset("sprvla")


def episode_of(plans, *, success=False, rewinding=()):
    queries = tuple(QueryRecord(i, i * 8, None, None, p, None, i in rewinding) for i, p in enumerate(plans))
    return Episode("ep", "-", "rollout", TASK, success, None, queries)


def counts(*values):
    return [None if c is None else Plan(count=c) for c in values]


def run_and_log(log, episode_id, answers, success, config=PAPER):
    """Run a live monitor over ``answers`` and log every query as a simulation runner would."""
    monitor = ProgressMonitor(config)
    monitor.reset(TASK)
    for q, answer in enumerate(answers):
        instruction = monitor.instruction
        decision = monitor.step(answer)
        log.write_query(
            episode_id,
            TASK,
            query=q,
            env_step=8 * q,
            answer=answer,
            decision=decision,
            instruction=instruction,
        )
    log.end_episode(episode_id, success=success, length=8 * len(answers))
    return monitor


def test_replay_of_our_log_finds_what_the_live_monitor_found(tmp_path):
    path = tmp_path / "log.jsonl"
    answers = [
        format_plan(Plan(count=c, trajectory=(Point(10 * c, 5),))) for c in (2, 1, 1, 2, 2, 9, 9, 9, 2)
    ]
    with RolloutLogWriter(path) as log:
        live = run_and_log(log, "drop", answers, success=False)
        run_and_log(log, "fine", [format_plan(Plan(count=c)) for c in (2, 2, 1, 1, 0)], success=True)
    fired_live = [d.step for d in live.decisions if d.anomaly is not None]
    results = list(replay(iter_episodes([path]), {"paper": PAPER, "sprvla": SPRVLA}))
    drop, fine = results
    assert drop.first("paper").query == fired_live[0] == 4
    assert drop.first("paper").env_step == 32
    # the answers given under the live rewind (queries 5-7) are skipped, as the live monitor skipped them
    assert [f.query for f in drop.firings["paper"]] == fired_live
    assert drop.counts == (2, 1, 1, 2, 2, None, None, None, 2)
    assert fine.firings == {"paper": (), "sprvla": ()}


def test_replay_of_spr_frames(tmp_path):
    frames = [
        {
            "timestep": 8 * i,
            "subtask_count": c,
            "trajectory": [[i, i]],
            "subtask_points": None,
            "reset_mode": False,
            "reset_counter": 0,
            "action": None,
            "done": False,
        }
        for i, c in enumerate([3, 3, 2, 0, 0])
    ]
    (tmp_path / "ep.json").write_text(json.dumps(frames))
    (result,) = replay(iter_episodes([tmp_path]), {"paper": PAPER, "sprvla": SPRVLA})
    assert result.first("paper") is None  # a collapse is no regression in the paper's rule
    fired = result.first("sprvla")
    assert (fired.query, fired.env_step, fired.detector) == (4, 32, "count_regression")
    assert "collapsed" in fired.reason


def test_recorded_rewind_is_skipped_and_resets_the_detector():
    plans = counts(1, 2, 7, 7, 7, 2, 3, 3)
    result = replay_episode(episode_of(plans, rewinding={2, 3, 4}), {"paper": PAPER})
    # [1, 2] alone never fires; after the rewind the history restarts at [2, 3, 3] and fires at query 7
    assert [f.query for f in result.firings["paper"]] == [7]


def test_a_detector_instance_can_be_replayed_and_is_reset_per_episode():
    detector = CountRegression(3, confirm=1)
    for _ in range(2):
        result = replay_episode(episode_of(counts(1, 2)), {"custom": detector})
        assert [f.query for f in result.firings["custom"]] == [1]
    with pytest.raises(
        TypeError, match="a configuration must be a MonitorConfig or a Detector, actual type: int"
    ):
        replay_episode(episode_of(counts(1)), {"bad": 3})


def test_replay_needs_a_config():
    with pytest.raises(ValueError, match="replay needs at least one configuration"):
        list(replay([], {}))


def test_strict_parse_ignores_undecodable_action_tokens():
    text = (
        "The number of subtasks is 2. Based on these information, along with other images from different "
        "camera views as additional information, the action that the robot should take is [[ä, ö]]."
    )
    record = QueryRecord(0, None, None, text, None, None, False)
    assert read_plan(record, strict=True).count == 2
    assert read_plan(QueryRecord(0, None, None, "no phrase here", None, None, False), strict=True) is None


def test_replay_streams_an_endless_generator():
    def endless():
        rng = random.Random(0)
        for i in itertools.count():
            yield synthetic_episode(rng, f"ep{i}", success=bool(i % 2))

    first = list(itertools.islice(replay(endless(), {"paper": PAPER}), 50))
    assert len(first) == 50 and first[-1].episode_id == "ep49"


answers = st.one_of(
    st.none(),
    st.builds(
        Plan,
        count=st.one_of(st.none(), st.integers(0, 4)),
        trajectory=st.one_of(
            st.none(), st.sampled_from([(Point(1, 1),), (Point(1, 2),), (Point(3, 1), Point(4, 4))])
        ),
    ),
)


@settings(max_examples=150, deadline=None)
@given(st.lists(answers, max_size=30), st.sampled_from(["paper", "sprvla"]))
def test_replay_first_firing_equals_the_live_monitors_first_anomaly(plans, preset):
    config = MonitorConfig.preset(preset)
    monitor = ProgressMonitor(config)
    monitor.reset(TASK)
    live = [d.step for d in (monitor.step(p) for p in plans) if d.anomaly is not None]
    first = replay_episode(episode_of(plans), {"c": config}).first("c")
    assert (first.query if first else None) == (live[0] if live else None)


# (success, first detection, queries) per episode -> expected metrics
METRIC_CASES = [
    pytest.param(
        [],
        dict(precision=None, recall=None, false_alarm_rate=None, mean_queries_to_detection=None),
        id="empty",
    ),
    pytest.param(
        [(False, 4, 10), (False, None, 10), (True, 0, 5), (True, None, 5)],
        dict(
            precision=0.5,
            recall=0.5,
            false_alarm_rate=0.5,
            mean_queries_to_detection=5.0,
            mean_queries_before_end=5.0,
            max_queries_to_detection=5,
        ),
        id="one-of-each",
    ),
    pytest.param(
        [(False, 0, 3), (False, 2, 3), (True, None, 3), (None, 1, 3)],
        dict(
            precision=1.0,
            recall=1.0,
            false_alarm_rate=0.0,
            mean_queries_to_detection=2.0,
            mean_queries_before_end=1.0,
            max_queries_to_detection=3,
            flagged_unlabelled=1,
            episodes=4,
        ),
        id="first-and-last-query",
    ),
    pytest.param(
        [(True, 1, 4), (True, 3, 4)],
        dict(
            precision=0.0,
            recall=None,
            false_alarm_rate=1.0,
            flagged_successes=2,
            mean_queries_to_detection=None,
        ),
        id="only-false-alarms",
    ),
]


@pytest.mark.parametrize(("episodes", "expected"), METRIC_CASES)
def test_metrics_hand_computed(episodes, expected):
    acc = MetricsAccumulator("cfg")
    for success, first, queries in episodes:
        acc.add(success=success, first_detection=first, queries=queries)
    got = acc.result().to_dict()
    assert {k: got[k] for k in expected} == expected


def test_metrics_reject_a_detection_outside_the_episode():
    with pytest.raises(
        ValueError, match=r"first_detection must be in \[0, queries\) = \[0, 3\), actual value: 3"
    ):
        MetricsAccumulator("c").add(success=False, first_detection=3, queries=3)


@given(
    st.lists(st.tuples(st.sampled_from([True, False, None]), st.integers(1, 20), st.booleans()), max_size=40)
)
def test_metrics_invariants(rows):
    acc = MetricsAccumulator("c")
    for success, queries, flagged in rows:
        acc.add(success=success, first_detection=queries - 1 if flagged else None, queries=queries)
    m = acc.result()
    assert m.successes + m.failures <= m.episodes == len(rows)
    for value in (m.precision, m.recall, m.false_alarm_rate):
        assert value is None or 0.0 <= value <= 1.0
    assert m.flagged_failures <= m.failures and m.flagged_successes <= m.successes
    assert (m.mean_queries_before_end == 0.0) if m.flagged_failures else m.mean_queries_before_end is None


def test_markdown_table_over_synthetic_episodes():
    acc = MetricsAccumulator("paper")
    for result in replay(synthetic_episodes(40, seed=3), {"paper": PAPER}):
        first = result.first("paper")
        acc.add(
            success=result.success,
            first_detection=None if first is None else first.index,
            queries=result.queries,
        )
    table = markdown_table([acc.result()]).splitlines()
    assert table[0].startswith("| config | episodes |") and table[2].startswith("| paper | 40 |")


def test_the_replay_and_calibrate_example_runs():
    import subprocess
    import sys
    from pathlib import Path

    example = Path(__file__).resolve().parents[1] / "examples" / "replay_and_calibrate.py"
    result = subprocess.run([sys.executable, str(example)], capture_output=True, text=True, check=False)
    assert result.returncode == 0, result.stderr
    assert "calibrated on" in result.stdout and "| cfg | 200 |" in result.stdout
