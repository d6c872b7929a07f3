"""The gripper's 2D track on the model grid: exact (projection) or from images (a locator).

A track is a ``(T, 2)`` float array of grid points ``(x, y)``; NaN marks a frame where the gripper
was not found (behind the camera, or the locator lost it); smoothing interpolates those.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from numpy.typing import NDArray

from spr_reference.curation.episode import GRID_SIZE, DemoEpisode
from spr_reference.curation.errors import CurationError

__all__ = ["ImageTrack", "Locator", "ProjectedTrack", "TemplateLocator", "TrackSource", "to_gray"]


@runtime_checkable
class TrackSource(Protocol):
    """Gives the gripper's grid track of an episode."""

    def track(self, episode: DemoEpisode) -> NDArray[np.float64]:
        """The ``(T, 2)`` grid track (NaN where unknown)."""
        ...


@runtime_checkable
class Locator(Protocol):
    """Finds the grip site in images."""

    def locate(self, frames: NDArray[np.uint8]) -> NDArray[np.float64]:
        """Pixels ``(T, 2)`` as ``(col, row)`` of the grip site in ``(T, H, W, 3)`` frames; NaN if lost."""
        ...


@dataclass(frozen=True, slots=True)
class ProjectedTrack:
    """The exact track: the episode's grid pixels, or its 3D grip positions through its camera.

    Example:
        >>> ep = DemoEpisode("d", "go", np.zeros((2, 7)), grip_pixels=np.array([[1.0, 2.0], [3.0, 4.0]]))
        >>> ProjectedTrack().track(ep).tolist()
        [[1.0, 2.0], [3.0, 4.0]]
    """

    def track(self, episode: DemoEpisode) -> NDArray[np.float64]:
        """The exact ``(T, 2)`` grid track of ``episode``."""
        if episode.grip_pixels is not None:
            return np.array(episode.grip_pixels, dtype=np.float64)
        if episode.grip_positions is not None and episode.camera is not None:
            return episode.camera.to_grid(episode.grip_positions)
        raise CurationError(
            "has neither grip_pixels nor grip_positions with a camera; use an image locator",
            demo=episode.demo_id,
        )


@dataclass(frozen=True, slots=True)
class ImageTrack:
    """The track found in the episode's frames by a :class:`Locator`."""

    locator: Locator

    def track(self, episode: DemoEpisode) -> NDArray[np.float64]:
        """The ``(T, 2)`` grid track located in ``episode.frames``."""
        if episode.frames is None:
            raise CurationError("has no frames to locate the gripper in", demo=episode.demo_id)
        pixels = np.asarray(self.locator.locate(episode.frames), dtype=np.float64)
        height, width = episode.frames.shape[1:3]
        return np.asarray(pixels * np.array([GRID_SIZE / width, GRID_SIZE / height]), dtype=np.float64)


def to_gray(frames: NDArray[np.uint8]) -> NDArray[np.float32]:
    """Luma of ``(..., 3)`` uint8 images as float32 in ``[0, 1]``."""
    weights = np.array([0.299, 0.587, 0.114], dtype=np.float32) / 255.0
    return np.asarray(frames, dtype=np.float32) @ weights


def _features(frames: NDArray[np.uint8], color: bool) -> NDArray[np.float32]:
    """``(T, H, W, C)`` float32 features in ``[0, 1]``: RGB, or luma as one channel."""
    if color:
        return np.asarray(frames, dtype=np.float32) / 255.0
    return to_gray(frames)[..., None]


@dataclass(frozen=True, slots=True)
class TemplateLocator:
    """Grip-site locator by normalised cross-correlation with appearance templates learned in sim.

    No downloaded weights: :meth:`fit` cuts patches around known grip pixels (the exact track of a
    few simulated demos) and keeps up to ``max_templates`` of them, spread over the demos, so the
    gripper's changing appearance (open, closed, near, far) is covered. The patches are centred
    ``offset`` rows *above* the grip site, on the hand: the grip site itself, a dark gap between
    the fingers, looks much like a small dark object, while the hand does not. A frame's score map
    is the best correlation over the templates, minus ``motion_weight`` per ``search_radius`` of
    distance from the previous detection; windows with less contrast than ``min_contrast`` are
    damped so a flat table never wins by dividing by nearly zero. :meth:`locate` searches within
    ``search_radius`` pixels of the previous detection (the whole image for the first frame, or
    when no match reaches ``min_score``); NaN where nothing reaches ``min_score``.

    Args:
        templates: ``(k, h, w, c)`` patches (``c`` = 3 for RGB, 1 for grey), odd sides.
        offset: rows between a template's centre and the grip site below it.
        search_radius: pixels around the previous detection to search, or ``None`` for the whole image.
        min_score: lowest accepted correlation in ``[-1, 1]``.
        min_contrast: feature standard deviation (``[0, 1]`` scale) below which windows are damped.
        motion_weight: score penalty per ``search_radius`` of distance from the previous detection.

    Example:
        >>> rng = np.random.default_rng(0)
        >>> frames = rng.integers(0, 255, (3, 32, 32, 3), dtype=np.uint8)
        >>> loc = TemplateLocator.fit(frames, np.array([[10.0, 18.0]] * 3), half=4, offset=3)
        >>> loc.locate(frames[:1]).round().tolist()
        [[10.0, 18.0]]
    """

    templates: NDArray[np.float32]
    offset: int = 0
    search_radius: int | None = 12
    min_score: float = 0.3
    min_contrast: float = 0.02
    motion_weight: float = 0.1

    def __post_init__(self) -> None:
        t = np.asarray(self.templates, dtype=np.float32)
        if (
            t.ndim != 4
            or len(t) == 0
            or t.shape[1] % 2 == 0
            or t.shape[2] % 2 == 0
            or t.shape[3] not in (1, 3)
        ):
            raise ValueError(f"templates must be (k, h, w, 1 or 3) with odd sides, actual shape: {t.shape}")
        object.__setattr__(self, "templates", np.stack([_normalise(x) for x in t]))

    @classmethod
    def fit(
        cls,
        frames: NDArray[np.uint8],
        pixels: NDArray[np.floating[Any]],
        half: int = 11,
        offset: int | None = None,
        max_templates: int = 24,
        color: bool = True,
        **kwargs: Any,
    ) -> TemplateLocator:
        """Learn templates from frames ``(T, H, W, 3)`` and their exact grip pixels ``(T, 2)``.

        Args:
            frames: calibration frames.
            pixels: their exact grip pixels ``(col, row)`` in image pixels.
            half: patches are ``2 * half + 1`` pixels square.
            offset: rows above the grip site to centre patches on (default ``10 / 128`` of the height).
            max_templates: patches kept, evenly spread over the calibration frames.
            color: match RGB (else luma).
            **kwargs: the other :class:`TemplateLocator` settings.

        Frames whose patch would leave the image, or whose pixel is NaN, are skipped.
        """
        feats = _features(frames, color)
        height, width = feats.shape[1:3]
        offset = round(10 * height / 128) if offset is None else offset
        patches = []
        for image, (col, row) in zip(feats, np.asarray(pixels, dtype=np.float64), strict=True):
            if not (np.isfinite(col) and np.isfinite(row)):
                continue
            c, r = int(col), int(row) - offset
            if half <= c < width - half and half <= r < height - half:
                patches.append(image[r - half : r + half + 1, c - half : c + half + 1])
        if not patches:
            raise ValueError("no frame has its grip pixel far enough inside the image to cut a template")
        keep = np.unique(
            np.linspace(0, len(patches) - 1, min(max_templates, len(patches))).round().astype(int)
        )
        return cls(np.stack([patches[i] for i in keep]), offset=offset, **kwargs)

    def locate(self, frames: NDArray[np.uint8]) -> NDArray[np.float64]:
        """Grip pixels ``(T, 2)`` as ``(col, row)`` (pixel centres), NaN where lost."""
        feats = _features(frames, self.templates.shape[3] == 3)
        out = np.full((len(feats), 2), np.nan)
        previous: tuple[int, int] | None = None
        for i, image in enumerate(feats):
            found = self._match(image, previous)
            if found is None and previous is not None:
                found = self._match(image, None)
            if found is not None:
                out[i] = (found[0] + 0.5, found[1] + self.offset + 0.5)
                previous = found
        return out

    def _match(self, image: NDArray[np.float32], around: tuple[int, int] | None) -> tuple[int, int] | None:
        th, tw, channels = self.templates.shape[1:]
        hy, hx = th // 2, tw // 2
        height, width = image.shape[:2]
        r0, r1, c0, c1 = hy, height - hy, hx, width - hx  # centres whose patch fits
        local = around is not None and self.search_radius is not None
        if local:
            assert around is not None and self.search_radius is not None
            r0 = max(r0, around[1] - self.search_radius)
            r1 = min(r1, around[1] + self.search_radius + 1)
            c0 = max(c0, around[0] - self.search_radius)
            c1 = min(c1, around[0] + self.search_radius + 1)
        if r0 >= r1 or c0 >= c1:
            return None
        region = image[r0 - hy : r1 + hy, c0 - hx : c1 + hx]
        windows = sliding_window_view(region, (th, tw, channels))[:, :, 0]
        n = th * tw * channels
        sums = windows.sum(axis=(2, 3, 4))
        variance = (windows**2).sum(axis=(2, 3, 4)) - sums**2 / n
        norms = np.sqrt(np.maximum(variance, n * self.min_contrast**2))
        scores = np.einsum("ijklm,tklm->tij", windows, self.templates).max(axis=0) / norms
        best = np.unravel_index(int(np.argmax(scores)), scores.shape)
        if scores[best] < self.min_score:
            return None
        if local and self.motion_weight > 0:
            assert around is not None and self.search_radius is not None
            rows, cols = np.mgrid[r0:r1, c0:c1]
            distance = np.hypot(rows - around[1], cols - around[0]) / self.search_radius
            best = np.unravel_index(int(np.argmax(scores - self.motion_weight * distance)), scores.shape)
        return int(best[1]) + c0, int(best[0]) + r0


def _normalise(patch: NDArray[np.float32]) -> NDArray[np.float32]:
    centred = patch - patch.mean()
    norm = float(np.sqrt((centred**2).sum()))
    return np.asarray(centred / norm if norm > 1e-12 else centred, dtype=np.float32)
