"""The grip site projected through the camera lands on the gripper's pixels in rendered frames."""

from __future__ import annotations

import numpy as np
import pytest

from spr_reference.sim.camera import GRID_SIZE, CameraModel, ProjectedPoint, to_policy_image
from spr_reference.sim.env import SimEnv

pytestmark = pytest.mark.sim

_POSES = (  # translation actions held for a few steps: three distinct gripper poses
    np.array([0.0, 0.0, 0.0]),
    np.array([0.6, 0.5, -0.4]),
    np.array([-0.5, -0.8, -0.2]),
)


def _marker_centroid(env: SimEnv, size: int) -> tuple[float, float]:
    """Centroid (col, row) of a bright marker sphere drawn at the grip site."""
    model = env.sim.model
    site = env._grip_site_id
    rgba, radius = model.site_rgba[site].copy(), model.site_size[site].copy()
    plain = env.render(size=size).astype(int)
    model.site_rgba[site] = [0.0, 1.0, 0.0, 1.0]
    model.site_size[site] = [0.012, 0.012, 0.012]
    marked = env.render(size=size).astype(int)
    model.site_rgba[site], model.site_size[site] = rgba, radius
    mask = np.abs(marked - plain).sum(axis=2) > 60
    assert mask.sum() >= 3, "the marker is not visible in the rendered frame"
    rows, cols = np.nonzero(mask)
    return float(cols.mean()) + 0.5, float(rows.mean()) + 0.5


def _gripper_mask(env: SimEnv, size: int) -> np.ndarray:
    """Pixels that change when the gripper's geoms are hidden."""
    model = env.sim.model
    root = model.body_name2id(env.robot.gripper.root_body)
    geoms = [g for g in range(model.ngeom) if _descends(model, int(model.geom_bodyid[g]), root)]
    saved, saved_mat = model.geom_rgba[geoms].copy(), model.geom_matid[geoms].copy()
    shown = env.render(size=size).astype(int)
    model.geom_rgba[geoms, 3] = 0.0
    model.geom_matid[geoms] = -1  # a material's colour would override the geom's alpha
    hidden = env.render(size=size).astype(int)
    model.geom_rgba[geoms], model.geom_matid[geoms] = saved, saved_mat
    return np.abs(shown - hidden).sum(axis=2) > 30


def _descends(model: object, body: int, root: int) -> bool:
    while body > 0:
        if body == root:
            return True
        body = int(model.body_parentid[body])  # type: ignore[attr-defined]
    return False


@pytest.mark.parametrize("env_name", ["lift_env", "libero_env"])
@pytest.mark.parametrize("size", [96, 200])
def test_projected_grip_site_matches_rendered_gripper(
    env_name: str, size: int, request: pytest.FixtureRequest
) -> None:
    env: SimEnv = request.getfixturevalue(env_name)
    env.reset(0, render=False)
    for move in _POSES:
        for _ in range(8):
            env.step(np.concatenate([move, [0.0, 0.0, 0.0, -1.0]]))
        point = env.project(env.grip_pos, size=size)
        assert point.visible
        col, row = _marker_centroid(env, size)
        tolerance = 0.03 * size  # the marker is partly hidden by the fingers
        assert abs(point.col - col) < tolerance and abs(point.row - row) < tolerance, (point, col, row)
        mask = _gripper_mask(env, size)
        rows, cols = np.nonzero(mask)
        assert rows.size > 0, "the gripper is not visible"
        # The grip site lies between the fingers: inside the gripper's silhouette box, and the
        # nearest gripper pixel is close (fingers open 8 cm apart).
        assert cols.min() - 2 <= point.col <= cols.max() + 2 and rows.min() - 2 <= point.row <= rows.max() + 2
        nearest = np.hypot(cols + 0.5 - point.col, rows + 0.5 - point.row).min()
        assert nearest < 0.06 * size, f"no gripper pixel near the projected grip site {point.pixel}"


def test_points_outside_the_view_are_reported_not_clipped(lift_env: SimEnv) -> None:
    lift_env.reset(0, render=False)
    cam = lift_env.camera_model()
    behind = cam.position - 0.5 * (-cam.rotation[:, 2])
    far_side = cam.position + 1.0 * (-cam.rotation[:, 2]) + 5.0 * cam.rotation[:, 0]
    for world in (behind, far_side):
        point = cam.project(world, 128, 128)
        assert not point.visible
        assert point.grid is None and point.pixel is None
        assert all(0 <= v < GRID_SIZE for v in point.clamped_grid())


def test_grid_coordinates_scale_to_256() -> None:
    point = ProjectedPoint(col=63.9, row=0.2, depth=1.0, width=64, height=64)
    assert point.grid == (255, 0)
    assert ProjectedPoint(col=32.0, row=16.0, depth=1.0, width=64, height=64).grid == (128, 64)


def test_policy_orientation_is_raw_render_turned_180_degrees() -> None:
    raw = np.arange(12).reshape(2, 2, 3)
    out = to_policy_image(raw)
    assert np.array_equal(out, np.rot90(raw, 2))


def test_camera_model_rejects_unknown_camera(lift_env: SimEnv) -> None:
    with pytest.raises(ValueError, match="camera 'nope' is not in the scene"):
        CameraModel.from_sim(lift_env.sim, "nope")
