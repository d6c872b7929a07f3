"""Annotation files: the schema, and errors that name file, demo, segment and field."""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from spr_reference.curation import (
    AnnotationError,
    AnnotationSegmenter,
    CurationPipeline,
    DemoEpisode,
    load_annotations,
    parse_annotations,
)


def _doc(segments: Any, demo: str = "demo_0") -> dict[str, Any]:
    return {"format": "spr-annotations", "version": 1, "demos": {demo: segments}}


def test_load_and_segment(tmp_path: Path) -> None:
    path = tmp_path / "ann.json"
    path.write_text(
        json.dumps(
            _doc(
                [
                    {"start": 0, "end": 4, "description": "open the drawer"},
                    {"start": 6, "end": 9, "description": None},
                ]
            )
        )
    )
    ann = load_annotations(path)
    segments = AnnotationSegmenter(ann).segment(DemoEpisode("demo_0", "go", np.zeros((12, 7))))
    assert [(s.start, s.end, s.description) for s in segments] == [(0, 4, "open the drawer"), (6, 9, None)]


def test_annotation_descriptions_reach_the_records(tmp_path: Path) -> None:
    ann = parse_annotations(
        _doc(
            [
                {"start": 0, "end": 4, "description": "open the drawer"},
                {"start": 5, "end": 9, "description": "close it"},
            ]
        )
    )
    ep = DemoEpisode("demo_0", "tidy up", np.zeros((12, 7)), grip_pixels=np.zeros((12, 2)))
    rec = CurationPipeline(segmenter=AnnotationSegmenter(ann)).curate(ep).records()[0]
    assert [s.description for s in rec.plan.subtasks] == ["open the drawer", "close it"]


@pytest.mark.parametrize(
    ("doc", "message"),
    [
        ([], "a.json: must hold a JSON object, actual type: list"),
        (
            {"format": "x", "version": 1, "demos": {}},
            "a.json: field 'format': must be 'spr-annotations', actual value: 'x'",
        ),
        (
            {"format": "spr-annotations", "version": 2, "demos": {}},
            "a.json: field 'version': must be 1, actual value: 2",
        ),
        (
            {"format": "spr-annotations", "version": 1, "demos": {}, "extra": 1},
            "a.json: unknown top-level keys: ['extra']",
        ),
        (_doc([]), "a.json: demo 'demo_0': must be a non-empty list of segments"),
        (_doc([5]), "a.json: demo 'demo_0', segment 0: must be an object, actual value: 5"),
        (
            _doc([{"start": 0, "end": 3, "note": 1}]),
            "a.json: demo 'demo_0', segment 0: unknown keys: ['note']",
        ),
        (
            _doc([{"start": 0, "end": 3}, {"start": "4", "end": 9}]),
            "a.json: demo 'demo_0', "
            "segment 1, field 'start': must be an integer frame index, actual value: '4'",
        ),
        (
            _doc([{"start": True, "end": 3}]),
            "a.json: demo 'demo_0', "
            "segment 0, field 'start': must be an integer frame index, actual value: True",
        ),
        (
            _doc([{"start": -1, "end": 3}]),
            "a.json: demo 'demo_0', segment 0, field 'start': must be >= 0, actual value: -1",
        ),
        (
            _doc([{"start": 5, "end": 4}]),
            "a.json: demo 'demo_0', segment 0, field 'end': must be >= start (5), actual value: 4",
        ),
        (
            _doc([{"start": 0, "end": 4}, {"start": 4, "end": 9}]),
            "a.json: demo 'demo_0', "
            "segment 1, field 'start': must be after the end of segment 0 (4), actual value: 4",
        ),
        (
            _doc([{"start": 0, "end": 4, "description": "go to [1, 2]"}]),
            "a.json: demo 'demo_0', "
            "segment 0, field 'description': must not contain a bracketed integer pair",
        ),
        (
            _doc([{"start": 0, "end": 4, "description": 7}]),
            "a.json: demo 'demo_0', "
            "segment 0, field 'description': must be a string or null, actual value: 7",
        ),
    ],
)
def test_schema_errors(doc: Any, message: str) -> None:
    with pytest.raises(AnnotationError, match="^" + re.escape(message)):
        parse_annotations(doc, "a.json")


def test_segment_past_the_demo_end_names_demo_segment_field() -> None:
    ann = parse_annotations(_doc([{"start": 0, "end": 4}, {"start": 5, "end": 12}]), "a.json")
    with pytest.raises(
        AnnotationError,
        match=re.escape(
            "a.json: demo 'demo_0', "
            "segment 1, field 'end': must be < the demo's length (10), actual value: 12"
        ),
    ):
        AnnotationSegmenter(ann).segment(DemoEpisode("demo_0", "go", np.zeros((10, 7))))


def test_missing_demo_lists_the_annotated_ones() -> None:
    ann = parse_annotations(_doc([{"start": 0, "end": 4}]), "a.json")
    with pytest.raises(
        AnnotationError,
        match=re.escape("a.json: demo 'demo_9': has no segments for this demo; annotated demos: demo_0"),
    ):
        AnnotationSegmenter(ann).segment(DemoEpisode("demo_9", "go", np.zeros((10, 7))))


@pytest.mark.parametrize(
    ("content", "message"),
    [("{not json", "a.json: is not valid JSON: Expecting property name enclosed in double quotes at line 1")],
)
def test_load_errors(tmp_path: Path, content: str, message: str, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    Path("a.json").write_text(content)
    with pytest.raises(AnnotationError, match=re.escape(message)):
        load_annotations("a.json")
    with pytest.raises(AnnotationError, match=re.escape("missing.json: cannot be read")):
        load_annotations("missing.json")
