"""Items 1-2 of issue 15: a bad answer never raises, and a monitor step is atomic."""

from __future__ import annotations

import copy
import io
import json
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from progress_monitor import MonitorConfig, Plan, PlanParseError, ProgressMonitor, parse_plan
from progress_monitor.cli import main
from progress_monitor.offline import RolloutLogWriter
from strategies import WHITESPACE, action_chunks, answer_texts, plans

ACT = "the action that the robot should take is "


def test_every_isspace_character_is_listed_in_the_strategies() -> None:
    assert len(WHITESPACE) == 29 and {"\x1c", "\x1d", "\x1e", "\x1f", "\u2028", "\x85"} <= set(WHITESPACE)


@pytest.mark.parametrize("space", WHITESPACE, ids=[f"U+{ord(c):04X}" for c in WHITESPACE])
@pytest.mark.parametrize("strict", [True, False])
def test_item1_any_whitespace_inside_an_action_row(space: str, strict: bool) -> None:
    text = f"{ACT}[[1,{space}2],{space}[{space}3{space},4{space}]{space}]"
    assert parse_plan(text, strict=strict).actions == ((1.0, 2.0), (3.0, 4.0))


def test_item1_the_reported_answer_no_longer_crashes_step_replay_and_calibrate(tmp_path: Path) -> None:
    answer = "The number of subtasks is 2. " + ACT + "[[1,\x1c2]]"
    assert parse_plan(answer, strict=False).actions == ((1.0, 2.0),)
    monitor = ProgressMonitor(MonitorConfig.preset("paper"))
    monitor.reset("task")
    decision = monitor.step(answer)
    assert decision.parse_error is None and decision.subtask_count == 2
    log = tmp_path / "log.jsonl"
    with RolloutLogWriter(log) as writer:
        for query in range(4):
            writer.write_query("ep", "task", query=query, env_step=query, answer=answer)
        writer.end_episode("ep", success=True, length=4)
    out, err = io.StringIO(), io.StringIO()
    assert main(["replay", str(log), "--quiet"], stdout=out, stderr=err) == 0, err.getvalue()
    assert main(["calibrate", str(log), "--alpha", "0.5", "--quiet"], stdout=out, stderr=err) in (0, 3)


@pytest.mark.parametrize(
    "phrase",
    [
        ACT,
        "The trajectory of the end effector is ",
        "The positions of subtask goals are ",
        "The subtask goals are: x at ",
    ],
)
def test_item1_brackets_nested_deeper_than_the_json_scanner_goes(phrase: str) -> None:
    text = phrase + "[" * 60_000  # the fast paths' json scanner raises RecursionError on these
    assert parse_plan(text, strict=False).problems
    with pytest.raises(PlanParseError):
        parse_plan(text)


@settings(max_examples=300, deadline=None)
@given(st.one_of(answer_texts(), st.text(st.sampled_from(WHITESPACE) | st.characters(), max_size=60)))
def test_item1_lenient_parsing_never_raises(text: str) -> None:
    parse_plan(text, strict=False)


REPLAY = MonitorConfig(rewind={"mode": "reverse_replay", "replay_horizon": 4})


def test_item2_a_narrow_action_chunk_is_a_reported_problem() -> None:
    monitor = ProgressMonitor(REPLAY)
    monitor.reset("task")
    decision = monitor.step(Plan(count=2, actions=((0.1, 0.2),)))
    assert decision.step == 0 and decision.subtask_count == 2
    assert decision.parse_error == (
        "reverse_replay did not record the answer's actions: actions[0]: must have at least 7 "
        "dimensions, actual value: (0.1, 0.2)"
    )
    assert len(monitor.replay) == 0 and len(monitor.decisions) == 1
    bad = monitor.step(Plan(count=2), executed_actions=[(0.0,) * 7, ("x",) * 7])
    assert bad.parse_error is not None and bad.parse_error.startswith(
        "reverse_replay did not record executed_actions: actions[1]: must be a sequence of numbers"
    )
    assert len(monitor.replay) == 0  # all or nothing: the good first row is not recorded either


def _state(monitor: ProgressMonitor) -> dict[str, object]:
    return copy.deepcopy(monitor.state_dict())


@pytest.mark.parametrize("answer", [3, b"bytes", object()])
def test_item2_a_step_that_raises_changes_nothing(answer: object) -> None:
    monitor = ProgressMonitor(REPLAY)
    monitor.reset("task")
    monitor.step(Plan(count=1, actions=((0.1,) * 7,)))
    before = _state(monitor)
    with pytest.raises(TypeError):
        monitor.step(answer)  # type: ignore[arg-type]
    assert _state(monitor) == before


_answers = st.one_of(
    st.none(),
    answer_texts(),
    plans(),
    st.builds(Plan, count=st.none() | st.integers(0, 6), actions=st.none() | action_chunks()),
)


@settings(max_examples=150, deadline=None)
@given(
    st.sampled_from(["paper", "sprvla"]),
    st.sampled_from(["instruction", "reverse_replay"]),
    st.lists(_answers, max_size=25),
    st.data(),
)
def test_item2_random_episodes_never_raise_and_survive_state_round_trips(
    preset: str, mode: str, answers: list[object], data: st.DataObject
) -> None:
    config = MonitorConfig.preset(preset)
    config = config.model_copy(update={"rewind": config.rewind.model_copy(update={"mode": mode})})
    straight, resumed = ProgressMonitor(config), ProgressMonitor(config)
    straight.reset("task")
    resumed.reset("task")
    for answer in answers:
        expected = straight.step(answer)  # type: ignore[arg-type]
        if data.draw(st.booleans()):  # save, serialise and restore into a fresh monitor
            fresh = ProgressMonitor(config)
            fresh.load_state_dict(json.loads(json.dumps(resumed.state_dict())))
            resumed = fresh
        assert resumed.step(answer) == expected  # type: ignore[arg-type]
        assert len(straight.decisions) == expected.step + 1
