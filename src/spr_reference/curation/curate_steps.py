"""What both ``spr curate`` front ends share: the pipeline from the arguments, the settings
recorded with the output, and the guarded clearing of an output folder (``--overwrite``).

Used by :mod:`spr_reference.curation.cli` (harness demo files) and
:mod:`spr_reference.curation.sources.cli` (datasets); neither imports the other for these.
"""

from __future__ import annotations

import argparse
import json
import shutil
from collections.abc import Sequence
from pathlib import Path
from typing import Any

__all__ = ["build_pipeline", "clear_records_folder", "settings_of"]


def build_pipeline(args: argparse.Namespace, episodes: list[Any]) -> Any:
    """The :class:`CurationPipeline` the arguments describe."""
    from spr_reference.curation.annotations import AnnotationSegmenter, load_annotations
    from spr_reference.curation.depth import DepthCodes
    from spr_reference.curation.labels import LabelConfig
    from spr_reference.curation.pipeline import CurationPipeline
    from spr_reference.curation.regrasp import RegraspSegmenter
    from spr_reference.curation.rewind import RewindDataConfig
    from spr_reference.curation.segmentation import GripperSegmenter
    from spr_reference.curation.smoothing import JumpOutlierFilter, SegmentMedianFilter, compose
    from spr_reference.curation.track import ImageTrack, ProjectedTrack, TemplateLocator

    segmenter: Any = RegraspSegmenter(GripperSegmenter(min_duration=args.min_duration))
    if args.annotations is not None:
        segmenter = AnnotationSegmenter(load_annotations(args.annotations))
    track: Any = ProjectedTrack()
    if args.track == "template":
        import numpy as np

        calib = [ep for ep in episodes[: args.calibration_demos] if ep.frames is not None]
        if not calib:
            raise ValueError("--track template needs demos recorded with images (spr collect --image-size)")
        frames = np.concatenate([ep.frames for ep in calib])
        pixels = np.concatenate([ep.grip_pixels * np.array(ep.frames.shape[2:0:-1]) / 256.0 for ep in calib])
        track = ImageTrack(TemplateLocator.fit(frames, pixels))
    labels = LabelConfig(
        chunk=args.chunk,
        max_points=args.max_points,
        pad=args.pad,
        variant=args.variant,
        text_actions=not args.no_text_actions,
    )
    return CurationPipeline(
        segmenter=segmenter,
        track_source=track,
        smoother=compose([JumpOutlierFilter(), SegmentMedianFilter(args.median_window)]),
        labels=labels,
        rewind=None if args.no_rewind else RewindDataConfig(gripper=args.rewind_gripper),
        depth=DepthCodes(args.depth_grid, *args.depth_range) if args.depth_grid else None,
    )


def settings_of(args: argparse.Namespace, episodes: list[Any]) -> dict[str, Any]:
    keys = (
        "variant",
        "chunk",
        "max_points",
        "pad",
        "no_text_actions",
        "min_duration",
        "track",
        "calibration_demos",
        "median_window",
        "no_rewind",
        "rewind_gripper",
        "include_failed",
    )
    out: dict[str, Any] = {key: getattr(args, key) for key in keys}
    out["demos"] = str(args.demos.resolve())
    out["annotations"] = None if args.annotations is None else str(args.annotations.resolve())
    # Depth and wrist settings only matter (and are only recorded) when the demos have them, so a
    # folder curated from demos without them keeps the settings it had before these options.
    if any(ep.depth is not None for ep in episodes):
        out["depth_grid"] = args.depth_grid
        out["depth_range"] = list(args.depth_range)
    if any(ep.wrist_frames is not None for ep in episodes):
        out["wrist"] = not args.no_wrist
    return out


def clear_records_folder(out: Path, *, keep: Sequence[Path | None] = ()) -> None:
    """Delete ``out`` for ``--overwrite``, but only when it is a records folder we wrote.

    Nothing is deleted when ``out`` does not exist or is an empty folder.

    Raises:
        CurationError: ``out`` is a file, a non-empty folder without a valid ``manifest.json`` (not
            one of ours), or holds (or is) a path of ``keep`` (the input demos, the annotations).
    """
    from spr_reference.curation.errors import CurationError
    from spr_reference.curation.records import MANIFEST

    if not out.exists() and not out.is_symlink():
        return
    if out.is_symlink() or not out.is_dir():
        raise CurationError(f"--overwrite: {out} is not a folder; refusing to delete it")
    if not any(out.iterdir()):
        return
    root = out.resolve()
    for path in keep:
        if path is not None and path.resolve().is_relative_to(root):
            raise CurationError(f"--overwrite: {out} holds the input {path}; refusing to delete it")
    if not _ours(out):
        raise CurationError(
            f"--overwrite: {out} is not a records folder (no {MANIFEST}); refusing to delete it"
        )
    shutil.rmtree(out)


def _ours(out: Path) -> bool:
    """Whether ``out`` holds our records (a manifest that validates) or our SPRVLA layout."""
    from spr_reference.curation.records import read_manifest
    from spr_reference.curation.sprvla import FORMAT as SPRVLA
    from spr_reference.curation.sprvla import FORMAT_VERSION as SPRVLA_VERSION

    try:
        data = json.loads((out / "manifest.json").read_bytes().decode("utf-8"))
    except (OSError, ValueError, RecursionError):
        return False
    if isinstance(data, dict) and (data.get("format"), data.get("version")) == (SPRVLA, SPRVLA_VERSION):
        return True
    return read_manifest(out) is not None  # raises CurationError for a tampered one
