"""External subtask annotations: a JSON file of segments (start frame, end frame, description).

Schema (version 1)::

    {
      "format": "spr-annotations",
      "version": 1,
      "demos": {
        "demo_0": [
          {"start": 0, "end": 41, "description": "pick up the black bowl"},
          {"start": 42, "end": 97, "description": "place it on the plate"}
        ]
      }
    }

``start`` and ``end`` are inclusive frame indices (``0 <= start <= end``); segments of a demo are in
time order and do not overlap (gaps are allowed: a gap's frames count toward the next segment).
``description`` is optional (missing or ``null``: the task's templates describe the segment) and must
satisfy :func:`progress_monitor.description_problem`. No other keys are allowed.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Final

from progress_monitor import description_problem
from spr_reference.curation.episode import DemoEpisode
from spr_reference.curation.errors import AnnotationError
from spr_reference.curation.segmentation import Segment

__all__ = ["ANNOTATION_FORMAT", "AnnotationSegmenter", "Annotations", "load_annotations", "parse_annotations"]

ANNOTATION_FORMAT: Final = "spr-annotations"
_SEGMENT_KEYS: Final = frozenset({"start", "end", "description"})


@dataclass(frozen=True, slots=True)
class Annotations:
    """Validated annotations: per demo id, its segments.

    Example:
        >>> ann = parse_annotations({"format": "spr-annotations", "version": 1,
        ...     "demos": {"d": [{"start": 0, "end": 3, "description": "open the drawer"}]}})
        >>> ann.demos["d"][0].end
        3
    """

    path: str
    demos: Mapping[str, tuple[Segment, ...]]


def load_annotations(path: str | os.PathLike[str]) -> Annotations:
    """Read and validate an annotation file; raises :class:`AnnotationError` naming what is wrong."""
    name = os.fspath(path)
    try:
        with open(name, encoding="utf-8") as fh:
            data = json.load(fh)
    except OSError as err:
        raise AnnotationError(name, f"cannot be read: {err.strerror or err}") from None
    except json.JSONDecodeError as err:
        raise AnnotationError(name, f"is not valid JSON: {err.msg} at line {err.lineno}") from None
    return parse_annotations(data, name)


def parse_annotations(data: Any, path: str = "<annotations>") -> Annotations:
    """Validate already-decoded annotation JSON (see the module docstring for the schema)."""
    if not isinstance(data, dict):
        raise AnnotationError(path, f"must hold a JSON object, actual type: {type(data).__name__}")
    unknown = set(data) - {"format", "version", "demos"}
    if unknown:
        raise AnnotationError(path, f"unknown top-level keys: {sorted(unknown)}")
    if data.get("format") != ANNOTATION_FORMAT:
        raise AnnotationError(
            path, f"must be {ANNOTATION_FORMAT!r}, actual value: {data.get('format')!r}", field="format"
        )
    if data.get("version") != 1:
        raise AnnotationError(path, f"must be 1, actual value: {data.get('version')!r}", field="version")
    demos = data.get("demos")
    if not isinstance(demos, dict):
        raise AnnotationError(
            path, f"must be an object of demo id -> segments, actual: {demos!r}", field="demos"
        )
    out: dict[str, tuple[Segment, ...]] = {}
    for demo, segments in demos.items():
        if not isinstance(segments, list) or not segments:
            raise AnnotationError(path, "must be a non-empty list of segments", demo=demo)
        out[demo] = tuple(_segment(path, demo, i, seg) for i, seg in enumerate(segments))
        for i in range(1, len(out[demo])):
            if out[demo][i].start <= out[demo][i - 1].end:
                raise AnnotationError(
                    path,
                    f"must be after the end of segment {i - 1} ({out[demo][i - 1].end}), "
                    f"actual value: {out[demo][i].start}",
                    demo=demo,
                    segment=i,
                    field="start",
                )
    return Annotations(path, out)


def _segment(path: str, demo: str, index: int, seg: Any) -> Segment:
    if not isinstance(seg, dict):
        raise AnnotationError(path, f"must be an object, actual value: {seg!r}", demo=demo, segment=index)
    unknown = set(seg) - _SEGMENT_KEYS
    if unknown:
        raise AnnotationError(path, f"unknown keys: {sorted(unknown)}", demo=demo, segment=index)
    values = {}
    for key in ("start", "end"):
        value = seg.get(key)
        if isinstance(value, bool) or not isinstance(value, int):
            raise AnnotationError(
                path,
                f"must be an integer frame index, actual value: {value!r}",
                demo=demo,
                segment=index,
                field=key,
            )
        if value < 0:
            raise AnnotationError(
                path, f"must be >= 0, actual value: {value}", demo=demo, segment=index, field=key
            )
        values[key] = value
    if values["end"] < values["start"]:
        raise AnnotationError(
            path,
            f"must be >= start ({values['start']}), actual value: {values['end']}",
            demo=demo,
            segment=index,
            field="end",
        )
    description = seg.get("description")
    if description is not None:
        if not isinstance(description, str):
            raise AnnotationError(
                path,
                f"must be a string or null, actual value: {description!r}",
                demo=demo,
                segment=index,
                field="description",
            )
        problem = description_problem(description)
        if problem is not None:
            raise AnnotationError(
                path, f"{problem}: {description!r}", demo=demo, segment=index, field="description"
            )
    return Segment(values["start"], values["end"], description, kind="annotated")


@dataclass(frozen=True, slots=True)
class AnnotationSegmenter:
    """Segments read from :class:`Annotations`, looked up by the episode's ``demo_id``.

    Example:
        >>> import numpy as np
        >>> ann = parse_annotations({"format": "spr-annotations", "version": 1,
        ...     "demos": {"d": [{"start": 0, "end": 3}]}})
        >>> AnnotationSegmenter(ann).segment(DemoEpisode("d", "go", np.zeros((5, 7))))[0].end
        3
    """

    annotations: Annotations

    def segment(self, episode: DemoEpisode) -> tuple[Segment, ...]:
        """The annotated segments of ``episode``; raises :class:`AnnotationError` if absent or too long."""
        segments = self.annotations.demos.get(episode.demo_id)
        path = self.annotations.path
        if segments is None:
            known = sorted(self.annotations.demos)
            shown = ", ".join(known[:10]) + (" ..." if len(known) > 10 else "")
            raise AnnotationError(
                path, f"has no segments for this demo; annotated demos: {shown}", demo=episode.demo_id
            )
        for i, seg in enumerate(segments):
            if seg.end >= episode.length:
                raise AnnotationError(
                    path,
                    f"must be < the demo's length ({episode.length}), actual value: {seg.end}",
                    demo=episode.demo_id,
                    segment=i,
                    field="end",
                )
        return segments
