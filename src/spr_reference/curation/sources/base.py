"""What every demonstration source shares: the source protocol, lazy episodes, image orientations.

A *source* lists its demonstrations cheaply (:meth:`DemoSource.demos`: ids, instructions, tasks,
from metadata only) and loads one at a time (:meth:`DemoSource.load`), so a whole dataset streams
through the curation with the memory of one shard. :class:`LazyEpisodes` is the sequence
:func:`~spr_reference.curation.records.write_records` and
:func:`~spr_reference.curation.sprvla.write_sprvla` take.

**Orientations.** Datasets store the same camera view three ways:

- ``"opengl"``: MuJoCo's raw render, upside down (row 0 is the bottom of the view): LIBERO's
  released HDF5 (``macros_image_convention = "opengl"``) and the no-noops regeneration;
- ``"rot180"``: the raw render turned 180 degrees, i.e. the true view mirrored left-right: what
  OpenVLA, openpi, MolmoAct and SPR policies see, LeRobot's LIBERO datasets, and the harness
  (:mod:`spr_reference.sim.camera`);
- ``"upright"``: the true view (robosuite's ``"opencv"`` convention).

Relative to the true view, ``"opengl"`` flips the rows and ``"rot180"`` flips the columns.
Episodes are always built in the harness orientation ``"rot180"``, the one our model, our
evaluation and SPR see; :func:`to_policy_frames` turns stored frames into it and
:func:`pixels_in_orientation` takes a harness pixel back to a stored frame.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any, Final, Literal, Protocol, overload, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from spr_reference.curation.episode import DemoEpisode
from spr_reference.curation.errors import CurationError

__all__ = [
    "ORIENTATIONS",
    "DemoRef",
    "DemoSource",
    "LazyEpisodes",
    "Orientation",
    "SourceError",
    "pixels_in_orientation",
    "to_policy_frames",
]

Orientation = Literal["opengl", "rot180", "upright"]
ORIENTATIONS: Final[tuple[Orientation, ...]] = ("opengl", "rot180", "upright")


class SourceError(CurationError):
    """A dataset file does not follow its public format; the message names the file and the key.

    Example:
        >>> str(SourceError("a.hdf5", "missing dataset 'actions'", demo="demo_0"))
        "demo 'demo_0': a.hdf5: missing dataset 'actions'"
    """

    def __init__(self, path: str, detail: str, *, demo: str | None = None, frame: int | None = None) -> None:
        self.path = path
        self.source_detail = detail
        super().__init__(f"{path}: {detail}", demo=demo, frame=frame)

    def __reduce__(self) -> tuple[object, ...]:
        return (_rebuild, (self.path, self.source_detail, self.demo, self.frame))


def _rebuild(path: str, detail: str, demo: str | None, frame: int | None) -> SourceError:
    return SourceError(path, detail, demo=demo, frame=frame)


def _check_orientation(orientation: str) -> None:
    if orientation not in ORIENTATIONS:
        raise ValueError(f"orientation must be one of {list(ORIENTATIONS)}, actual value: {orientation!r}")


def to_policy_frames(frames: NDArray[np.uint8], orientation: str) -> NDArray[np.uint8]:
    """Frames ``(T, H, W, 3)`` stored in ``orientation`` turned into the harness orientation.

    Example:
        >>> f = np.arange(4, dtype=np.uint8).reshape(1, 2, 2, 1)
        >>> to_policy_frames(f, "opengl")[0, ..., 0].tolist()
        [[3, 2], [1, 0]]
        >>> to_policy_frames(f, "upright")[0, ..., 0].tolist()
        [[1, 0], [3, 2]]
    """
    _check_orientation(orientation)
    if orientation == "opengl":
        return np.ascontiguousarray(frames[:, ::-1, ::-1])
    if orientation == "upright":
        return np.ascontiguousarray(frames[:, :, ::-1])
    return np.asarray(frames)


def pixels_in_orientation(
    pixels: NDArray[np.floating[Any]], orientation: str, width: int, height: int
) -> NDArray[np.float64]:
    """Harness pixels ``(n, 2)`` as ``(col, row)`` (continuous: pixel ``i`` spans ``[i, i + 1)``)
    moved to a ``width`` x ``height`` frame stored in ``orientation``.

    Example:
        >>> pixels_in_orientation(np.array([[10.5, 2.5]]), "opengl", 128, 128).tolist()
        [[117.5, 125.5]]
    """
    _check_orientation(orientation)
    out = np.array(pixels, dtype=np.float64).reshape(-1, 2)
    if orientation in ("opengl", "upright"):
        out[:, 0] = width - out[:, 0]
    if orientation == "opengl":
        out[:, 1] = height - out[:, 1]
    return out


@dataclass(frozen=True, slots=True)
class DemoRef:
    """One demonstration of a source, as its metadata lists it (nothing loaded yet).

    Attributes:
        demo_id: unique id in the source (``"demo_3"``, ``"pick_up_the_..._demo/demo_3"``,
            ``"episode_000007"``).
        instruction: the task instruction.
        task: the harness task of its scene (``"libero_spatial/0"``), or ``None`` when unknown.
        suite: the LIBERO suite (``"libero_spatial"``), or ``None``.
        where: source-specific locator (file, group, rows...).
    """

    demo_id: str
    instruction: str
    task: str | None = None
    suite: str | None = None
    where: dict[str, Any] = field(default_factory=dict)


@runtime_checkable
class DemoSource(Protocol):
    """A dataset read one demonstration at a time."""

    kind: str

    def demos(self) -> tuple[DemoRef, ...]:
        """Every demonstration, in a fixed order (from metadata only)."""
        ...

    def load(self, ref: DemoRef) -> DemoEpisode:
        """One demonstration as an episode, aligned and in the harness orientation."""
        ...

    def actions(self, ref: DemoRef) -> NDArray[np.float64]:
        """The ``(T, 7)`` actions of one demonstration, aligned as :meth:`load` gives them
        (cheap: no images)."""
        ...

    def settings(self) -> dict[str, Any]:
        """JSON-ready description of the source (recorded in output manifests)."""
        ...


class LazyEpisodes(Sequence[DemoEpisode]):
    """The episodes of a source as a sequence that loads each one when it is indexed.

    ``demo_ids`` are known without loading anything, so a resumed curation skips finished
    shards without reading them.

    Example:
        >>> eps = LazyEpisodes(source)  # doctest: +SKIP
        >>> eps.demo_ids[:2], eps[0].length  # doctest: +SKIP
        (['demo_0', 'demo_1'], 117)
    """

    def __init__(self, source: DemoSource, refs: Sequence[DemoRef] | None = None) -> None:
        self.source = source
        self.refs: tuple[DemoRef, ...] = tuple(source.demos() if refs is None else refs)

    @property
    def demo_ids(self) -> list[str]:
        """The ids of the episodes, in order."""
        return [ref.demo_id for ref in self.refs]

    def __len__(self) -> int:
        return len(self.refs)

    @overload
    def __getitem__(self, index: int) -> DemoEpisode: ...

    @overload
    def __getitem__(self, index: slice) -> LazyEpisodes: ...

    def __getitem__(self, index: int | slice) -> DemoEpisode | LazyEpisodes:
        if isinstance(index, slice):
            return LazyEpisodes(self.source, self.refs[index])
        return self.source.load(self.refs[index])

    def __iter__(self) -> Iterator[DemoEpisode]:
        for ref in self.refs:
            yield self.source.load(ref)
