"""ProgressMonitor: the full loop, the presets' exact rules, state save/restore, events."""

from __future__ import annotations

import json
import re
from collections import deque

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from progress_monitor import (
    REWIND_INSTRUCTION,
    Anomaly,
    Decision,
    MonitorConfig,
    Plan,
    Point,
    ProgressMonitor,
    StateError,
    format_plan,
)

TASK = "put the black bowl on the plate"


def counts_to_plans(counts):
    return [None if c is None else Plan(count=c) for c in counts]


def run(monitor, answers, task=TASK):
    monitor.reset(task)
    return [monitor.step(a) for a in answers]


def test_quick_start_flow():
    monitor = ProgressMonitor(MonitorConfig.preset("paper"))
    decisions = run(monitor, counts_to_plans([2, 2, 3, 3, 1, 1, 1, 1]))
    assert [d.instruction == REWIND_INSTRUCTION for d in decisions] == [
        False,
        False,
        False,
        True,
        True,
        True,
        False,
        False,
    ]
    fired = decisions[3]
    assert fired.anomaly == Anomaly(
        "count_regression", 3, "remaining-subtask count rose: recent [3, 3] are all >= 1 above earlier [2, 2]"
    )
    assert fired.rewind_started and fired.drop_queued_actions and fired.rewinding
    assert fired.rewind_remaining == 3
    assert decisions[6].rewind_ended and decisions[6].drop_queued_actions
    assert decisions[6].instruction == TASK and not decisions[6].rewinding
    assert [d.mode for d in decisions[3:7]] == ["rewind", "rewind", "rewind", "normal"]


def test_answers_under_rewind_are_not_recorded_and_history_is_cleared():
    monitor = ProgressMonitor(MonitorConfig.preset("paper"))
    # the rewinding answers (9, 9, 9) would fire at once if they were recorded with 3, 3
    decisions = run(monitor, counts_to_plans([2, 3, 3, 9, 9, 9, 3, 4]))
    assert decisions[2].rewind_started
    assert [d.anomaly for d in decisions[3:]] == [None] * 5


def test_stagnation_fires_after_window_of_identical_plans():
    monitor = ProgressMonitor(MonitorConfig.preset("paper"))
    plan = Plan(count=1, trajectory=(Point(100, 100), Point(120, 90)))
    decisions = run(monitor, [plan] * 8)
    assert [d.anomaly is not None for d in decisions] == [False] * 7 + [True]
    assert decisions[7].anomaly.detector == "trajectory_stagnation"


def test_text_answers_are_parsed_and_bad_steps_do_not_break_the_monitor():
    monitor = ProgressMonitor(MonitorConfig.preset("paper"))
    good = [format_plan(Plan(count=c)) for c in (1, 2)]
    decisions = run(monitor, [good[0], "garbage \x00 text", None, good[1], good[1]])
    assert decisions[1].parse_error is not None
    assert decisions[2].parse_error == "no answer"
    assert decisions[4].anomaly is not None  # the bad steps were skipped (on_missing="skip")


def test_step_before_reset_and_bad_types():
    monitor = ProgressMonitor()
    with pytest.raises(
        StateError, match=re.escape("ProgressMonitor.step() called before reset(instruction)")
    ):
        monitor.step(Plan(count=1))
    monitor.reset(TASK)
    with pytest.raises(TypeError, match=re.escape("answer must be a str, a Plan or None, actual type: int")):
        monitor.step(3)


def test_reset_clears_everything():
    monitor = ProgressMonitor()
    run(monitor, counts_to_plans([1, 2, 2]))
    assert monitor.rewinding
    monitor.reset("another task")
    assert not monitor.rewinding and monitor.instruction == "another task" and monitor.events == []
    assert monitor.step(Plan(count=3)).step == 0


@pytest.mark.parametrize(
    ("rewind", "expected_started", "expected_suppressed"),
    [
        ({"max_rewinds": 1}, [2], {6: "max_rewinds"}),
        ({"cooldown": 3}, [2], {6: "cooldown"}),
        ({"cooldown": 2}, [2, 6], {}),
        ({"enabled": False}, [], {2: "disabled"}),
    ],
)
def test_cooldown_limit_and_disabled_rewinds(rewind, expected_started, expected_suppressed):
    monitor = ProgressMonitor(MonitorConfig(rewind={"steps": 1, **rewind}))
    decisions = run(monitor, counts_to_plans([1, 2, 2, 5, 1, 2, 2, 2]))
    assert [d.step for d in decisions if d.rewind_started] == expected_started
    assert {d.step: d.suppressed for d in decisions if d.suppressed} == expected_suppressed


def sprvla_oracle(counts, task=TASK):
    """The public evaluation loop's rules, written out literally (design notes, section 3)."""
    history = deque(maxlen=4)
    reset_mode, reset_counter = False, 0
    instructions = []
    for count in counts:
        if reset_mode:
            reset_counter += 1
            if reset_counter >= 3:
                reset_mode = False
                history.clear()
        elif count is not None:
            history.append(count)
            if len(history) >= 3:
                h = list(history)
                inc = h[-2] >= h[-3] + 1 and h[-1] >= h[-3] + 1
                dec = h[-2] <= h[-3] - 2 and h[-1] <= h[-3] - 2
                if len(h) == 4:
                    inc = inc and h[-2] >= h[-4] + 1 and h[-1] >= h[-4] + 1
                    dec = dec and h[-2] <= h[-4] - 2 and h[-1] <= h[-4] - 2
                if inc or dec:
                    reset_mode, reset_counter = True, 0
                    history.clear()
        instructions.append(REWIND_INSTRUCTION if reset_mode else task)
    return instructions


@settings(max_examples=300)
@given(st.lists(st.one_of(st.none(), st.integers(0, 8)), max_size=60))
def test_sprvla_preset_reproduces_the_public_loop(counts):
    monitor = ProgressMonitor(MonitorConfig.preset("sprvla"))
    decisions = run(monitor, counts_to_plans(counts))
    assert [d.instruction for d in decisions] == sprvla_oracle(counts)


def test_sprvla_skips_unparseable_text():
    monitor = ProgressMonitor(MonitorConfig.preset("sprvla"))
    texts = [
        format_plan(Plan(count=1)),
        "The number of subtasks is x.",
        format_plan(Plan(count=2)),
        format_plan(Plan(count=2)),
    ]
    decisions = run(monitor, texts)
    assert decisions[1].parse_error is not None
    assert decisions[3].rewind_started


answers = st.lists(
    st.one_of(
        st.none(),
        st.builds(
            Plan,
            count=st.one_of(st.none(), st.integers(0, 4)),
            trajectory=st.one_of(
                st.none(), st.sampled_from([(Point(1, 1),), (Point(1, 2),), (Point(1, 1), Point(3, 3))])
            ),
        ),
    ),
    max_size=50,
)


@given(answers, st.sampled_from(["paper", "sprvla"]))
def test_same_inputs_same_decisions(plans, preset):
    a, b = ProgressMonitor(MonitorConfig.preset(preset)), ProgressMonitor(MonitorConfig.preset(preset))
    assert run(a, plans) == run(b, plans)
    assert run(a, plans) == run(b, plans)  # and again after reset


@given(answers, st.integers(0, 50), st.sampled_from(["paper", "sprvla"]))
def test_state_dict_resumes_with_identical_decisions(plans, cut, preset):
    cut = min(cut, len(plans))
    full = run(ProgressMonitor(MonitorConfig.preset(preset)), plans)
    first = ProgressMonitor(MonitorConfig.preset(preset))
    run(first, plans[:cut])
    saved = json.loads(json.dumps(first.state_dict()))  # it survives JSON
    second = ProgressMonitor(MonitorConfig.preset(preset))
    second.load_state_dict(saved)
    rest = [second.step(p) for p in plans[cut:]]
    assert list(second.decisions) == full
    assert rest == full[cut:]


def test_load_state_dict_rejects_other_config_and_garbage():
    saved = ProgressMonitor(MonitorConfig.preset("paper")).state_dict()
    with pytest.raises(StateError, match="different MonitorConfig"):
        ProgressMonitor(MonitorConfig.preset("sprvla")).load_state_dict(saved)
    with pytest.raises(StateError, match="not a ProgressMonitor state"):
        ProgressMonitor().load_state_dict({"version": 99})


@given(answers, st.integers(1, 4), st.one_of(st.none(), st.integers(0, 3)), st.integers(0, 3))
def test_rewind_length_and_limit_hold_for_any_answers(plans, steps, max_rewinds, cooldown):
    cfg = MonitorConfig(
        count={"window": 3},
        stagnation={"window": 3},
        rewind={"steps": steps, "max_rewinds": max_rewinds, "cooldown": cooldown},
    )
    decisions = run(ProgressMonitor(cfg), plans)
    starts = [d.step for d in decisions if d.rewind_started]
    assert max_rewinds is None or len(starts) <= max_rewinds
    for s in starts:
        window = decisions[s : s + steps + 1]
        if len(window) == steps + 1:
            assert [d.instruction for d in window] == [REWIND_INSTRUCTION] * steps + [TASK]
            assert window[-1].rewind_ended
            assert not any(d.rewind_started for d in window[1:])


def test_events_are_plain_dicts():
    monitor = ProgressMonitor()
    run(monitor, counts_to_plans([1, 2, 2]))
    events = monitor.events
    assert json.loads(json.dumps(events)) == events
    assert events[2]["anomaly"]["detector"] == "count_regression"
    assert events[2]["mode"] == "rewind"
    assert [Decision.from_event(e) for e in events] == list(monitor.decisions)


def test_reverse_replay_mode_returns_actions_and_keeps_instruction():
    cfg = MonitorConfig(rewind={"mode": "reverse_replay", "replay_horizon": 3})
    chunk = lambda x: ((x, 0, 0, 0, 0, 0, -1.0),)  # noqa: E731
    plans = [Plan(count=c, actions=chunk(0.1 * (i + 1))) for i, c in enumerate([1, 2, 2])]
    decisions = run(ProgressMonitor(cfg), plans)
    fired = decisions[2]
    assert fired.rewind_started and fired.drop_queued_actions and not fired.rewinding
    assert fired.instruction == TASK
    assert [round(a[0], 6) for a in fired.recovery_actions] == [-0.3, -0.2, -0.1]


def test_custom_detector_is_used():
    class AlwaysFires:
        name = "always"

        def update(self, step, plan):
            return Anomaly(self.name, step, "always")

        def reset(self):
            pass

    monitor = ProgressMonitor(detector=AlwaysFires())
    monitor.reset(TASK)
    assert monitor.step(None).anomaly.detector == "always"
    with pytest.raises(StateError, match="has no state_dict"):
        monitor.state_dict()
