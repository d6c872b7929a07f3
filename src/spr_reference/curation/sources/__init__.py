"""Demonstration sources: the datasets people already have, streamed into curation episodes.

========== ============================================ =====================================
kind       what                                         reader
========== ============================================ =====================================
harness    this project's ``spr collect`` HDF5           :func:`~spr_reference.curation.read_hdf5_episodes`
libero     LIBERO's released ``<task>_demo.hdf5``        :class:`LiberoHdf5Source`
no-noops   OpenVLA's regenerated LIBERO HDF5             :class:`NoNoopsSource`
lerobot    LeRobot v2.x / v3.0 dataset folders           :class:`LeRobotSource`
========== ============================================ =====================================

Example:
    >>> source = open_source("libero_spatial_no_noops/")  # doctest: +SKIP
    >>> write_records(LazyEpisodes(source), "out/", CurationPipeline(), settings={})  # doctest: +SKIP
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Final

from spr_reference.curation.sources.base import (
    ORIENTATIONS,
    DemoRef,
    DemoSource,
    LazyEpisodes,
    Orientation,
    SourceError,
    pixels_in_orientation,
    to_policy_frames,
)
from spr_reference.curation.sources.lerobot import LeRobotSource
from spr_reference.curation.sources.libero_hdf5 import LiberoHdf5Source
from spr_reference.curation.sources.nonoops import NoNoopsSource
from spr_reference.curation.sources.scene import LiberoScenes, Scenes

__all__ = [
    "ORIENTATIONS",
    "SOURCE_KINDS",
    "DemoRef",
    "DemoSource",
    "LazyEpisodes",
    "LeRobotSource",
    "LiberoHdf5Source",
    "LiberoScenes",
    "NoNoopsSource",
    "Orientation",
    "Scenes",
    "SourceError",
    "detect_source",
    "open_source",
    "pixels_in_orientation",
    "to_policy_frames",
]

SOURCE_KINDS: Final = ("harness", "libero", "no-noops", "lerobot")
"""The input kinds ``spr curate --source`` takes (``auto`` detects one)."""


def detect_source(path: str | os.PathLike[str]) -> str:
    """The kind of dataset at ``path`` (one of :data:`SOURCE_KINDS`).

    A folder with ``meta/info.json`` is LeRobot; an HDF5 file (or the first below a folder) whose
    ``data`` group has ``format = "spr-demos"`` is the harness's, one with ``bddl_file_name`` is
    LIBERO's release, one without attributes the no-noops regeneration.

    Raises:
        SourceError: nothing readable at ``path``.
    """
    root = Path(path)
    if root.is_dir() and (root / "meta" / "info.json").is_file():
        return "lerobot"
    from spr_reference.curation.sources.libero_hdf5 import _h5py, demo_files

    first = demo_files(root)[0]
    try:
        with _h5py().File(first, "r") as fh:
            attrs = dict(fh["data"].attrs) if "data" in fh else None
    except OSError as err:
        raise SourceError(str(first), f"not a readable HDF5 file ({err})") from None
    if attrs is None:
        raise SourceError(str(first), "missing group 'data'")
    if attrs.get("format") in ("spr-demos", b"spr-demos"):
        return "harness"
    return "libero" if "bddl_file_name" in attrs else "no-noops"


def open_source(path: str | os.PathLike[str], kind: str = "auto", **options: Any) -> DemoSource:
    """The source reading ``path`` (``kind`` ``"auto"`` detects it); ``options`` go to its class.

    Raises:
        ValueError: ``kind`` is unknown, or is ``"harness"`` (read those with ``read_hdf5_episodes``).
    """
    if kind == "auto":
        kind = detect_source(path)
    classes: dict[str, Any] = {
        "libero": LiberoHdf5Source,
        "no-noops": NoNoopsSource,
        "lerobot": LeRobotSource,
    }
    if kind in classes:
        return classes[kind](path, **options)  # type: ignore[no-any-return]
    if kind == "harness":
        raise ValueError("harness demo files are read with spr_reference.curation.read_hdf5_episodes")
    raise ValueError(f"kind must be 'auto' or one of {list(SOURCE_KINDS)}, actual value: {kind!r}")
