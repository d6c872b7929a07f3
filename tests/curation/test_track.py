"""Grip tracks: the exact projection (matrix == the harness camera) and the template locator."""

from __future__ import annotations

import math

import numpy as np
import pytest

from spr_reference.curation import (
    CameraProjection,
    CurationError,
    DemoEpisode,
    ImageTrack,
    ProjectedTrack,
    TemplateLocator,
)


def _rotation(yaw: float, pitch: float) -> np.ndarray:
    cy, sy, cp, sp = math.cos(yaw), math.sin(yaw), math.cos(pitch), math.sin(pitch)
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    rx = np.array([[1, 0, 0], [0, cp, -sp], [0, sp, cp]])
    return rz @ rx


def test_matrix_matches_harness_camera_model() -> None:
    camera_mod = pytest.importorskip("spr_reference.sim.camera")
    rng = np.random.default_rng(3)
    cam = camera_mod.CameraModel(np.array([1.0, 0.0, 1.5]), _rotation(1.2, 0.9), 45.0)
    points = np.array([0.0, 0.0, 0.8]) + rng.uniform(-0.3, 0.3, size=(50, 3))
    expected = np.array([[p.col, p.row] for p in cam.project_many(points, 128, 96)])
    proj = CameraProjection.from_camera_model(cam, 128, 96)
    np.testing.assert_allclose(proj.to_pixels(points), expected, atol=1e-9)
    grid = proj.to_grid(points)
    np.testing.assert_allclose(grid, expected * [256 / 128, 256 / 96], atol=1e-9)


def test_projected_track_from_positions() -> None:
    matrix = np.array([[1.0, 0, 0, 0], [0, 1, 0, 0], [0, 0, 0, 1]])
    ep = DemoEpisode(
        "d",
        "go",
        np.zeros((3, 7)),
        grip_positions=np.array([[1.0, 2, 0], [3, 4, 0], [5, 6, 0]]),
        camera=CameraProjection(matrix, 64, 64),
    )
    np.testing.assert_allclose(ProjectedTrack().track(ep), [[4, 8], [12, 16], [20, 24]])


def test_behind_camera_is_nan() -> None:
    proj = CameraProjection(np.array([[1.0, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0]]), 10, 10)
    assert np.isnan(proj.to_pixels(np.array([[1.0, 1.0, -1.0]]))).all()


def test_projected_track_needs_a_source() -> None:
    with pytest.raises(CurationError, match="demo 'd': has neither grip_pixels nor grip_positions"):
        ProjectedTrack().track(DemoEpisode("d", "go", np.zeros((3, 7))))


def _blob_frames(centres: np.ndarray, size: int = 48, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    frames = rng.integers(90, 140, size=(len(centres), size, size, 3)).astype(np.uint8)
    yy, xx = np.mgrid[:size, :size]
    for f, (cx, cy) in zip(frames, centres, strict=True):
        ring = np.hypot(xx - cx, yy - cy) < 4
        f[ring] = (20, 20, 20)
        f[(np.abs(xx - cx) < 1.5) & (np.abs(yy - cy - 5) < 3)] = (240, 240, 240)
    return frames


def test_template_locator_follows_a_moving_blob() -> None:
    centres = np.c_[np.linspace(10, 38, 15), np.linspace(12, 30, 15)]
    frames = _blob_frames(centres)
    locator = TemplateLocator.fit(frames[:5], centres[:5] + 0.5, half=6, search_radius=6)
    found = locator.locate(frames)
    err = np.linalg.norm(found - (np.floor(centres) + 0.5), axis=1)
    assert err.max() <= 1.5
    track = ImageTrack(locator).track(DemoEpisode("d", "go", np.zeros((15, 7)), frames=frames))
    np.testing.assert_allclose(track, found * 256 / 48)


def test_template_locator_reports_nan_when_lost() -> None:
    frames = _blob_frames(np.array([[20.0, 20.0]]))
    locator = TemplateLocator.fit(frames, np.array([[20.5, 20.5]]), half=6, min_score=0.99)
    flat = np.full((1, 48, 48, 3), 128, np.uint8)
    assert np.isnan(locator.locate(flat)).all()


def test_template_needs_odd_sides() -> None:
    with pytest.raises(
        ValueError,
        match=r"templates must be \(k, h, w, 1 or 3\) with odd sides, actual shape: \(1, 4, 5, 1\)",
    ):
        TemplateLocator(np.zeros((1, 4, 5, 1), np.float32))
