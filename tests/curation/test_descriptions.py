"""Template descriptions from the task structure; annotations win; mismatches name the demo."""

from __future__ import annotations

import re

import numpy as np
import pytest

from progress_monitor._plan import description_problem
from spr_reference.curation import (
    CurationError,
    DemoEpisode,
    GoalSpec,
    Segment,
    TaskStructure,
    TemplateDescriber,
)


def _ep(*goals: GoalSpec) -> DemoEpisode:
    return DemoEpisode("demo_2", "do it", np.zeros((20, 7)), task=TaskStructure(goals) if goals else None)


@pytest.mark.parametrize(
    ("goals", "kinds", "expected"),
    [
        (
            (GoalSpec("on", "black bowl", "plate"),),
            ["grasp", "release"],
            ["pick up the black bowl", "place it on the plate"],
        ),
        (
            (GoalSpec("in", "butter", "basket"),),
            ["grasp", "release"],
            ["pick up the butter", "place it in the basket"],
        ),
        ((GoalSpec("lift", "red cube"),), ["grasp", "hold"], ["pick up the red cube", "lift it up"]),
        (
            (GoalSpec("on", "a", "b"), GoalSpec("in", "c", "d")),
            ["grasp", "release", "grasp", "release"],
            ["pick up the a", "place it on the b", "pick up the c", "place it in the d"],
        ),
        ((), ["grasp", "release"], ["grasp the object", "release the object"]),
    ],
)
def test_templates(goals: tuple[GoalSpec, ...], kinds: list[str], expected: list[str]) -> None:
    segments = tuple(Segment(2 * i, 2 * i + 1, kind=k) for i, k in enumerate(kinds))
    out = TemplateDescriber().describe(_ep(*goals), segments)
    assert [s.description for s in out] == expected
    assert all(description_problem(d) is None for d in expected)


def test_a_successful_episode_may_end_holding_the_object_at_its_goal() -> None:
    goals = (GoalSpec("in", "salad dressing", "basket"),)
    segments = (Segment(0, 9, kind="grasp"), Segment(10, 19, kind="hold"))
    out = TemplateDescriber().describe(_ep(*goals), segments)
    assert [s.description for s in out] == ["pick up the salad dressing", "place it in the basket"]
    failed = DemoEpisode(
        "demo_2", "do it", np.zeros((20, 7)), task=TaskStructure(goals), meta={"success": False}
    )
    with pytest.raises(CurationError, match="subtask 1 is a hold but the task expects a release here"):
        TemplateDescriber().describe(failed, segments)
    early = (Segment(0, 4, kind="hold"), Segment(5, 9, kind="release"))
    with pytest.raises(CurationError, match="subtask 0 is a hold but the task expects a grasp here"):
        TemplateDescriber().describe(_ep(*goals), early)


def test_annotated_description_is_kept() -> None:
    segments = (Segment(0, 3, "grab the bowl", kind="annotated"), Segment(4, 9, kind="release"))
    out = TemplateDescriber().describe(_ep(GoalSpec("on", "bowl", "plate")), segments)
    assert [s.description for s in out] == ["grab the bowl", "place it on the plate"]


def test_count_mismatch_names_demo() -> None:
    segments = (Segment(0, 3, kind="grasp"),)
    with pytest.raises(
        CurationError,
        match=re.escape(
            "demo 'demo_2': found 1 subtasks (grasp@3) but the task's goals give 2 (grasp, release)"
        ),
    ):
        TemplateDescriber().describe(_ep(GoalSpec("on", "bowl", "plate")), segments)


def test_kind_mismatch_names_demo_and_frame() -> None:
    segments = (Segment(0, 3, kind="release"), Segment(4, 9, kind="grasp"))
    with pytest.raises(
        CurationError,
        match=re.escape("demo 'demo_2', frame 3: subtask 0 is a release but the task expects a grasp"),
    ):
        TemplateDescriber().describe(_ep(GoalSpec("on", "bowl", "plate")), segments)


def test_bad_template_output_is_refused() -> None:
    segments = (Segment(0, 3, kind="grasp"), Segment(4, 9, kind="release"))
    with pytest.raises(
        CurationError, match=re.escape("description of subtask 0 must not start with a list separator")
    ):
        TemplateDescriber(pick=", {object}").describe(_ep(GoalSpec("on", "bowl", "plate")), segments)
