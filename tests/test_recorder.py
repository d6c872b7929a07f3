"""The state recorder: a FIFO of (step, value) readings, oldest first, at every fill level."""

from __future__ import annotations

import re

import pytest

from progress_monitor import ConfigError, Reading, StateRecorder


@pytest.mark.parametrize(
    ("recorded", "values", "steps", "full"),
    [
        (0, (), (), False),
        (2, ("v0", "v1"), (0, 1), False),  # one short
        (3, ("v0", "v1", "v2"), (0, 1, 2), True),  # exactly full
        (4, ("v1", "v2", "v3"), (1, 2, 3), True),  # one over: the oldest dropped
    ],
)
def test_readings_at_each_fill_level(
    recorded: int, values: tuple[str, ...], steps: tuple[int, ...], full: bool
):
    rec = StateRecorder[str](capacity=3)
    for i in range(recorded):
        rec.record(i, f"v{i}")
    readings = tuple(Reading(s, v) for s, v in zip(steps, values, strict=True))
    assert (rec.values, rec.steps, rec.readings, rec.full, len(rec)) == (
        values,
        steps,
        readings,
        full,
        len(values),
    )
    assert tuple(rec) == readings and all(type(r) is Reading for r in rec)
    if readings:
        assert (rec[0], rec[-1]) == (readings[0], readings[-1])
    assert repr(rec) == f"StateRecorder(capacity=3, readings={list(readings)!r})"
    rec.clear()
    assert (rec.values, rec.steps, len(rec)) == ((), (), 0)


@pytest.mark.parametrize("capacity", [0, -1, 1.5, True, "3"])
def test_bad_capacity_names_the_value(capacity: object):
    with pytest.raises(
        ConfigError, match=re.escape(f"capacity: must be an integer >= 1, actual value: {capacity!r}")
    ):
        StateRecorder(capacity)  # type: ignore[arg-type]
