"""Texture swap: the table's pixels change, deterministically, and a nominal reset undoes it."""

from __future__ import annotations

import re

import numpy as np
import pytest

from spr_reference.conditions.perturbations import PerturbationSet, SurfaceColor, SurfaceTexture
from spr_reference.conditions.textures import PATTERNS, procedural_texture
from spr_reference.sim.env import SimEnv
from spr_reference.sim.textures import TextureStore, surface_textures

pytestmark = pytest.mark.sim

# Bare table top seen by lift's agentview (clear of the cube and the robot), world frame.
_TABLE_POINTS = ((0.15, 0.2, 0.8), (0.15, -0.2, 0.8), (0.25, 0.0, 0.8))


def _image(env: SimEnv, pset: PerturbationSet | None) -> np.ndarray:
    env.set_perturbations(pset)
    obs = env.reset(0)
    assert obs.image is not None
    return obs.image


def _table_patches(env: SimEnv, image: np.ndarray) -> np.ndarray:
    patches = []
    for point in _TABLE_POINTS:
        seen = env.project(np.array(point))
        assert seen.visible
        r, c = int(seen.row), int(seen.col)
        patches.append(image[r - 2 : r + 3, c - 2 : c + 3].astype(int))
    return np.stack(patches)


def test_texture_swap_changes_the_table_and_is_deterministic(lift_env: SimEnv) -> None:
    nominal = _image(lift_env, None)
    pset = PerturbationSet(seed=4, items=(SurfaceTexture(surfaces=("table",)),))
    swapped, again = _image(lift_env, pset), _image(lift_env, pset)
    other = _image(lift_env, PerturbationSet(seed=5, items=(SurfaceTexture(surfaces=("table",)),)))
    assert np.array_equal(swapped, again)
    assert not np.array_equal(swapped, other)
    diff = np.abs(_table_patches(lift_env, swapped) - _table_patches(lift_env, nominal))
    assert diff.mean() > 20, diff.mean()
    assert np.array_equal(_image(lift_env, None), nominal)  # the original texture is back


def test_texture_swap_composes_with_a_tint(lift_env: SimEnv) -> None:
    items = (SurfaceTexture(surfaces=("table", "floor", "wall")), SurfaceColor())
    a = _image(lift_env, PerturbationSet(seed=1, items=items))
    b = _image(lift_env, PerturbationSet(seed=1, items=items))
    assert np.array_equal(a, b)
    lift_env.set_perturbations(None)


def test_surfaces_find_their_textures(lift_env: SimEnv) -> None:
    model = lift_env.sim.model
    table, floor, wall = (surface_textures(model, s) for s in ("table", "floor", "wall"))
    assert table and floor and wall and not set(table) & set(floor)


@pytest.mark.parametrize("kind", PATTERNS)
def test_procedural_textures_are_seeded_two_colour_images(kind: str) -> None:
    colours = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    a = procedural_texture(kind, 40, 60, colours, 6, np.random.default_rng(3))  # type: ignore[arg-type]
    b = procedural_texture(kind, 40, 60, colours, 6, np.random.default_rng(3))  # type: ignore[arg-type]
    assert a.shape == (40, 60, 3) and a.dtype == np.uint8 and np.array_equal(a, b)
    assert a[..., 0].max() > 200 and a[..., 2].max() > 200 and np.all(a[..., 1] == 0)


def test_texture_store_checks_the_image_size(lift_env: SimEnv) -> None:
    texid = surface_textures(lift_env.sim.model, "floor")[0]
    h, w, _ = lift_env.texture_shape(texid)
    with pytest.raises(
        ValueError, match=re.escape(f"texture {texid} is {h}x{w}, actual image shape: (2, 2, 3)")
    ):
        TextureStore().write(lift_env.sim, texid, np.zeros((2, 2, 3), dtype=np.uint8))


def test_texture_specs_round_trip_through_json() -> None:
    pset = PerturbationSet(
        seed=2, items=(SurfaceTexture(surfaces=("wall",), patterns=("noise",), cells=(2, 4)),)
    )
    assert PerturbationSet.model_validate_json(pset.model_dump_json()) == pset
