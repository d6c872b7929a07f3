"""Task structure from recorded settings (robosuite names, LIBERO BDDL goals); no simulator needed."""

from __future__ import annotations

from pathlib import Path

import pytest

from spr_reference.curation import GoalSpec, task_structure_from_settings
from spr_reference.curation.hdf5 import task_structure_from_bddl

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


def test_libero_task_structure_from_bddl() -> None:
    pytest.importorskip("scipy")  # the harness's object naming lives beside its geometry
    structure = task_structure_from_bddl(_BDDL)
    assert structure is not None
    assert structure.goals == (
        GoalSpec("on", "akita black bowl", "plate"),
        GoalSpec("in", "butter", "basket"),
    )


def test_non_pick_place_goals_give_none(tmp_path: Path) -> None:
    pytest.importorskip("scipy")
    assert (
        task_structure_from_bddl(_BDDL.replace("(On akita_black_bowl_1 plate_1)", "(Open microwave_1)"))
        is None
    )
    assert task_structure_from_bddl("(define (problem x))") is None
    assert task_structure_from_settings({"task": {"family": "libero", "name": "no_such_suite/0"}}) is None
    assert task_structure_from_settings({}) is None
