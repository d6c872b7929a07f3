"""Task structure from recorded settings (robosuite names, LIBERO BDDL goals); no simulator needed."""

from __future__ import annotations

from pathlib import Path

import pytest

from spr_reference.curation import GoalSpec, task_structure_from_settings

_BDDL = """(define (problem LIBERO_Tabletop_Manipulation)
  (:objects akita_black_bowl_1 - akita_black_bowl plate_1 - plate)
  (:goal
    (And (On akita_black_bowl_1 plate_1) (In butter_1 basket_1_contain_region))
  )
)
"""


@pytest.mark.parametrize(
    ("env_class", "goals"),
    [
        ("Lift", (GoalSpec("lift", "red cube"),)),
        ("Stack", (GoalSpec("on", "red cube", "green cube"),)),
    ],
)
def test_robosuite_tasks(env_class: str, goals: tuple[GoalSpec, ...]) -> None:
    structure = task_structure_from_settings({"task": {"family": "robosuite", "env_class": env_class}})
    assert structure is not None and structure.goals == goals


def test_libero_goals_from_bddl(tmp_path: Path) -> None:
    pytest.importorskip("scipy")  # the harness's object naming lives beside its geometry
    path = tmp_path / "task.bddl"
    path.write_text(_BDDL)
    structure = task_structure_from_settings({"task": {"family": "libero", "bddl_file": str(path)}})
    assert structure is not None
    assert structure.goals == (
        GoalSpec("on", "akita black bowl", "plate"),
        GoalSpec("in", "butter", "basket"),
    )


def test_non_pick_place_goals_give_none(tmp_path: Path) -> None:
    pytest.importorskip("scipy")
    path = tmp_path / "task.bddl"
    path.write_text(_BDDL.replace("(On akita_black_bowl_1 plate_1)", "(Open microwave_1)"))
    assert task_structure_from_settings({"task": {"family": "libero", "bddl_file": str(path)}}) is None
    assert task_structure_from_settings({"task": {"family": "libero", "bddl_file": "/nonexistent"}}) is None
    assert task_structure_from_settings({}) is None
