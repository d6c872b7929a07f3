"""The package's public names, the strategies' protocols and picklable errors."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

import spr_reference.curation as curation
from spr_reference.curation import (
    AnnotationError,
    AnnotationSegmenter,
    CurationError,
    Describer,
    GripperSegmenter,
    ImageTrack,
    JumpOutlierFilter,
    Locator,
    ProjectedTrack,
    Segmenter,
    SegmentMedianFilter,
    TemplateDescriber,
    TemplateLocator,
    TrackSmoother,
    TrackSource,
    compose,
    parse_annotations,
)


def test_all_is_sorted_and_exists() -> None:
    def key(name: str) -> tuple[int, str]:  # constants, then classes, then the rest (isort style)
        return (0 if name.isupper() else 1 if name[0].isupper() else 2, name)

    assert curation.__all__ == sorted(curation.__all__, key=key)
    for name in curation.__all__:
        assert hasattr(curation, name), name


@pytest.mark.parametrize(
    ("instance", "protocol"),
    [
        (GripperSegmenter(), Segmenter),
        (
            AnnotationSegmenter(parse_annotations({"format": "spr-annotations", "version": 1, "demos": {}})),
            Segmenter,
        ),
        (TemplateDescriber(), Describer),
        (ProjectedTrack(), TrackSource),
        (ImageTrack(TemplateLocator(np.ones((1, 3, 3, 1), np.float32))), TrackSource),
        (TemplateLocator(np.ones((1, 3, 3, 3), np.float32)), Locator),
        (JumpOutlierFilter(), TrackSmoother),
        (SegmentMedianFilter(), TrackSmoother),
        (compose([JumpOutlierFilter()]), TrackSmoother),
    ],
)
def test_strategies_follow_their_protocols(instance: object, protocol: type) -> None:
    assert isinstance(instance, protocol)


@pytest.mark.parametrize(
    "error",
    [
        CurationError("bad", demo="demo_1", frame=3),
        CurationError("bad"),
        AnnotationError("a.json", "must be 1", demo="d", segment=2, field="end"),
    ],
)
def test_errors_pickle(error: CurationError) -> None:
    back = pickle.loads(pickle.dumps(error))
    assert type(back) is type(error) and str(back) == str(error)
    assert (back.demo, back.frame) == (error.demo, error.frame)
