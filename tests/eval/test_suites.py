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


def test_unknown_suite_lists_the_valid_ones() -> None:
    with pytest.raises(
        ValueError, match=re.escape("unknown suite 'fog'; valid suites: " + ", ".join(SUITES))
    ):
        suite_setup("fog", "lift", episode=0, seed=0)
