"""Drawer-aware picking: the scene's collision geometry, and the slide that takes a bowl out from
under the cabinet's top before it rises (``libero_spatial/4``)."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest

from spr_reference.expert.clearance import exit_offset, hull, polygon_gap, scene_prisms
from spr_reference.expert.scripted import ExpertConfig, Phase, ScriptedExpert
from spr_reference.sim.env import EnvConfig, SimEnv, make_env

pytestmark = pytest.mark.sim

BOWL = "akita_black_bowl_1"
SQUARE = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])


@pytest.mark.parametrize(
    ("shift", "gap"),
    [
        ((2.0, 0.0), 1.0),  # one unit apart
        ((1.0, 0.0), 0.0),  # touching
        ((0.75, 0.0), -0.25),  # overlapping by a quarter
        ((0.0, 0.0), -1.0),  # the same square
        ((2.0, 2.0), 1.0),  # diagonal: the best axis gives a lower bound of the distance
    ],
)
def test_polygon_gap_of_unit_squares(shift: tuple[float, float], gap: float) -> None:
    assert polygon_gap(SQUARE, SQUARE + np.array(shift)) == pytest.approx(gap)


def test_hull_drops_inner_points_and_runs_counter_clockwise() -> None:
    points = np.array([[0.0, 0.0], [1.0, 0.0], [0.5, 0.5], [1.0, 1.0], [0.0, 1.0], [0.2, 0.7]])
    out = hull(points)
    assert sorted(map(tuple, out.tolist())) == sorted(map(tuple, SQUARE.tolist()))
    area = 0.5 * np.sum(out[:, 0] * np.roll(out[:, 1], -1) - np.roll(out[:, 0], -1) * out[:, 1])
    assert area == pytest.approx(1.0)


@pytest.fixture(scope="module")
def drawer_env() -> Iterator[SimEnv]:
    env = make_env("libero_spatial/4", EnvConfig(image_size=64))
    yield env
    env.close()


def test_a_bowl_on_the_table_needs_no_slide(libero_env: SimEnv) -> None:
    libero_env.reset(0, render=False)
    assert not np.any(exit_offset(libero_env, libero_env.goals[0].obj))


def test_the_slide_points_out_of_the_drawer(drawer_env: SimEnv) -> None:
    drawer_env.reset(3, render=False)  # the bowl lies partly under the cabinet's top
    offset = exit_offset(drawer_env, BOWL)
    assert 0.003 < np.linalg.norm(offset) < 0.04
    # the drawer slides out along world +y (the cabinet is turned 156 degrees)
    assert offset[1] / np.linalg.norm(offset) > 0.7


@pytest.mark.parametrize("state", [3, 16])  # without the slide, the rim catches under the top
def test_the_bowl_stays_below_the_overhang_until_clear(drawer_env: SimEnv, state: int) -> None:
    obs = drawer_env.reset(state, render=False)
    expert = ScriptedExpert(drawer_env, ExpertConfig(chunk_size=1))
    expert.reset()
    slid, floor = False, None
    for _ in range(drawer_env.task.max_steps):
        out = expert(obs, drawer_env.instruction)
        if expert.phase is Phase.LIFT:
            ext = drawer_env.object_extents(BOWL)
            floor = float(ext.low[2]) if floor is None else floor
            shape = hull(ext.corners)
            above = [p for p in scene_prisms(drawer_env, BOWL) if p.low > floor + 0.03]
            if any(polygon_gap(shape, p.hull) < 0.003 for p in above):  # under the cabinet's top
                slid = True
                assert ext.low[2] - floor < 0.015, "the bowl rose before it was clear of the overhang"
        obs = drawer_env.step(out.actions[0])
        if drawer_env.check_success():
            break
    assert drawer_env.check_success()
    assert slid, "the bowl never started under the overhang: the test checks nothing"
