"""Public SPR evaluation logs, written exactly as the public code writes them (issue 14, items 1-4, 15).

``spr_public_log`` transcribes ``run_libero_eval_vllm.py``; these tests read its output back and
check that replay sees the queries, the prompts and the rewinds the public loop saw.
"""

from __future__ import annotations

import io
import re

import pytest

from progress_monitor import MonitorConfig, Point
from progress_monitor.cli import main
from progress_monitor.offline import iter_episodes, replay
from progress_monitor.offline._metrics import MetricsAccumulator
from spr_public_log import EXAMPLES, answer, moving, public_episode, write_public_episode

REWIND = "return to initial position"
SUCCESS, FAILED, RESCUED, STUCK = EXAMPLES


@pytest.fixture
def logs(tmp_path):
    prompts = {}
    for i, (answers, success_at) in enumerate(EXAMPLES, 1):
        data, asked = public_episode(answers, episode=i, success_at=success_at)
        path = write_public_episode(tmp_path, data)
        prompts[path.with_suffix("").as_posix()] = asked
    return tmp_path, prompts


def read(folder, **kw):
    errors = []
    episodes = list(iter_episodes([folder], on_error=errors.append, **kw))
    return {e.episode_id: e for e in episodes}, errors


def test_the_public_layout_reads_without_a_bad_record(logs):
    folder, prompts = logs
    episodes, errors = read(folder)
    assert errors == []  # before: every frame was skipped (subtask_points are dicts)
    assert set(episodes) == set(prompts)
    first = next(e for e in episodes.values() if e.success)
    plan = first.queries[0].plan
    assert plan.count == 2 and plan.subtasks[0].description == "pick up the alphabet soup"
    assert plan.next_point == Point(82, 146)


def test_queries_and_prompts_line_up_with_the_public_loop(logs):
    folder, prompts = logs
    episodes, _ = read(folder)
    for episode_id, asked in prompts.items():
        episode = episodes[episode_id]
        assert len(episode.queries) == len(asked), episode_id  # one query per model call
        assert [q.rewinding for q in episode.queries] == [p == REWIND for p in asked], episode_id
        assert episode.extra["frames_per_query"] == 8
        assert episode.extra["frames_per_query_source"] == "inferred"


def test_replay_fires_where_the_public_loop_rewound(logs):
    folder, prompts = logs
    episodes, _ = read(folder)
    results = {r.episode_id: r for r in replay(episodes.values(), {"sprvla": MonitorConfig.preset("sprvla")})}
    for episode_id, asked in prompts.items():
        first_rewind = next((q for q, p in enumerate(asked) if p == REWIND), None)
        trigger = None if first_rewind is None else first_rewind - 1
        first = results[episode_id].first("sprvla")
        assert (None if first is None else first.index) == trigger, episode_id
        assert results[episode_id].rewinds == (() if trigger is None else (trigger,))


def test_repeated_frames_do_not_look_like_stagnation(logs):
    folder, _ = logs
    episodes, _ = read(folder)
    paper = {"paper": MonitorConfig.preset("paper")}
    results = {r.episode_id: r for r in replay(episodes.values(), paper)}
    success = next(r for r in results.values() if r.success and not r.rescued)
    assert success.firings["paper"] == ()  # each frame as a query "stagnated" at query 7
    stuck = next(r for r in results.values() if r.success is False and not r.rewinds)
    assert stuck.first("paper").detector == "trajectory_stagnation"


@pytest.mark.parametrize(("given", "source"), [(8, "given"), (None, "inferred")])
def test_frames_per_query_given_or_inferred(logs, given, source):
    folder, _ = logs
    episodes, _ = read(folder, query_every=given)
    assert {e.extra["frames_per_query_source"] for e in episodes.values()} == {source}


def test_a_log_that_cannot_tell_borrows_the_previous_logs_chunk(tmp_path):
    for i, answers in enumerate([moving([2, 2, 1]), [answer(2, 100)] * 3], 1):
        write_public_episode(tmp_path, public_episode(answers, episode=i)[0])
    episodes = list(iter_episodes([tmp_path]))
    assert [e.extra["frames_per_query_source"] for e in episodes] == ["inferred", "earlier log"]
    assert [len(e.queries) for e in episodes] == [3, 3]


def test_rescued_episodes_are_not_false_alarms(logs):
    folder, _ = logs
    episodes, _ = read(folder)
    acc = MetricsAccumulator("sprvla")
    for r in replay(episodes.values(), {"sprvla": MonitorConfig.preset("sprvla")}):
        first = r.first("sprvla")
        acc.add(
            success=r.success,
            first_detection=None if first is None else first.index,
            queries=r.queries,
            rescued=r.rescued,
        )
    m = acc.result()
    assert (m.successes, m.rescued, m.flagged_rescued, m.flagged_successes) == (2, 1, 1, 0)
    assert m.false_alarm_rate == 0.0 and m.recall == 0.5  # the stuck failure has no count rise


def run(*argv):
    out, err = io.StringIO(), io.StringIO()
    code = main([str(a) for a in argv], stdout=out, stderr=err)
    return code, out.getvalue(), err.getvalue()


def test_the_replay_report_says_what_each_firing_was(logs, tmp_path):
    folder, _ = logs
    code, out, err = run("replay", folder, "-c", "preset:sprvla", "--quiet")
    assert code == 0, err
    lines = out.splitlines()
    assert any(line.endswith("-> episode failed: detected") for line in lines)
    rescued = "-> episode succeeded after the recorded rewind at query 5: rescued, not a false alarm"
    assert any(line.endswith(rescued) for line in lines)
    assert any(re.match(r"missed failures \[sprvla\]: 1 of 2: .*success=False", line) for line in lines)
    assert "| rescued (flagged) |" in out and "| 1 (1) |" in out
    code, _, err = run("replay", folder, "-c", "preset:sprvla")
    assert "spr logs: 8 frame(s) per query (inferred) in 4 log(s)" in err


def test_calibration_says_to_use_unmonitored_rollouts(logs):
    folder, _ = logs
    _, out, _ = run("calibrate", folder, "--alpha", "0.5", "--holdout", "0", "--quiet")
    assert "note: 2 episode(s) have a rewind of the recorded run" in out
    assert "Calibrate on rollouts recorded without the monitor acting" in out


def test_the_timeline_marks_detectors_rewinds_and_puts_errors_first(logs, tmp_path):
    pytest.importorskip("matplotlib")
    folder, _ = logs
    png = tmp_path / "timeline.png"
    code, _, err = run(
        "replay", folder, "-c", "preset:paper", "--plot", png, "--plot-episodes", "2", "--quiet"
    )
    assert code == 0, err
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
