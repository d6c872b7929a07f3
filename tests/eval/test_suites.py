"""Suite names -> harness perturbation and fault specs; LIBERO-PRO mapping."""

from __future__ import annotations

import re

import pytest

from spr_reference.eval.suites import SUITES, SuiteNotApplicable, suite_setup

KINDS = {
    "camera": "camera_pose",
    "robot-init": "robot_init_joints",
    "light": "lighting",
    "background": "surface_color",
    "layout": "object_layout",
    "distractor": "distractor",
    "texture": "surface_texture",
    "language": "paraphrase",
    "noise": "image_noise",
    "blur": "image_blur",
}


@pytest.mark.parametrize(("suite", "kind"), sorted(KINDS.items()))
def test_perturbation_suites_map_to_seeded_specs(suite: str, kind: str) -> None:
    setup = suite_setup(suite, "lift", episode=3, seed=11)
    assert setup.task == "lift"
    assert setup.faults == ()
    assert setup.perturbations.seed == 11
    assert [item.kind for item in setup.perturbations.items] == [kind]


def test_nominal_changes_nothing() -> None:
    setup = suite_setup("nominal", "stack", episode=0, seed=1)
    assert (setup.task, setup.perturbations, setup.faults) == ("stack", None, ())


def test_faults_cycle_by_episode() -> None:
    kinds = [suite_setup("faults", "lift", episode=i, seed=0).faults[0].kind for i in range(5)]
    assert kinds == ["drop_object", "knock_object", "push_arm", "block_arm", "drop_object"]


def test_libero_pro_suite_swaps_the_task() -> None:
    assert suite_setup("libero-pro:lan", "libero_object/3", episode=0, seed=0).task == "libero_object_lan/3"
    with pytest.raises(SuiteNotApplicable, match=re.escape("applies to LIBERO tasks only, not to 'lift'")):
        suite_setup("libero-pro:lan", "lift", episode=0, seed=0)


@pytest.mark.parametrize(
    ("suite", "task", "runs", "model"),
    [
        ("libero-pro:lan", "libero_object/3", "libero_object_lan/3", "libero_object/3"),
        ("libero-pro:swap", "libero_spatial/0", "libero_spatial_swap/0", "libero_spatial/0"),
        ("nominal", "libero_object/3", "libero_object/3", "libero_object/3"),
        ("drop", "lift", "lift", "lift"),
        ("camera", "libero_object/1", "libero_object/1", "libero_object/1"),
    ],
)
def test_a_renamed_task_is_served_by_the_model_of_the_task_it_replaces(
    suite: str, task: str, runs: str, model: str
) -> None:
    setup = suite_setup(suite, task, episode=0, seed=0)
    assert (setup.task, setup.model_task) == (runs, model)


def test_unknown_suite_lists_the_valid_ones() -> None:
    with pytest.raises(
        ValueError, match=re.escape("unknown suite 'fog'; valid suites: " + ", ".join(SUITES))
    ):
        suite_setup("fog", "lift", episode=0, seed=0)
