"""Data curation: plain demonstrations -> See-Plan-Rewind training records.

Each step is a small replaceable strategy (a ``Protocol`` and frozen-dataclass implementations)
composed by :class:`CurationPipeline`::

    from spr_reference.curation import CurationPipeline, read_hdf5_episodes, write_records

    episodes = read_hdf5_episodes("demos.hdf5")
    write_records(episodes, "out/", CurationPipeline(), settings={})

Needs numpy; ``tqdm`` to write records, ``matplotlib`` for previews, ``h5py`` and the harness for
HDF5 input. The datasets people already have (LIBERO HDF5, LeRobot) are read by
:mod:`spr_reference.curation.sources`; SPRVLA's parquet layout is written by
:mod:`spr_reference.curation.sprvla`. The record format and the reader are in
:mod:`spr_reference.curation.records`; see ``docs/curation.md``.
"""

from spr_reference.curation.annotations import (
    ANNOTATION_FORMAT,
    Annotations,
    AnnotationSegmenter,
    load_annotations,
    parse_annotations,
)
from spr_reference.curation.depth import (
    DEPTH_FAR,
    DEPTH_LEVELS,
    DEPTH_NEAR,
    DepthCodes,
    depth_from_codes,
    quantise_depth,
)
from spr_reference.curation.descriptions import Describer, TemplateDescriber
from spr_reference.curation.episode import GRID_SIZE, CameraProjection, DemoEpisode, GoalSpec, TaskStructure
from spr_reference.curation.errors import AnnotationError, CurationError
from spr_reference.curation.hdf5 import episode_from_demo, read_hdf5_episodes, task_structure_from_settings
from spr_reference.curation.labels import VARIANTS, FrameLabels, LabelConfig, compute_labels
from spr_reference.curation.pipeline import CuratedEpisode, CurationPipeline, CurationRecord, default_smoother
from spr_reference.curation.preview import draw_plan, write_previews
from spr_reference.curation.records import Record, RecordDataset, WriteSummary, iter_records, write_records
from spr_reference.curation.regrasp import RegraspSegmenter
from spr_reference.curation.rewind import RewindDataConfig, reverse_actions
from spr_reference.curation.segmentation import GripperSegmenter, Retry, Segment, Segmenter
from spr_reference.curation.smoothing import (
    JumpOutlierFilter,
    SegmentMedianFilter,
    TrackSmoother,
    compose,
    discretise,
)
from spr_reference.curation.track import ImageTrack, Locator, ProjectedTrack, TemplateLocator, TrackSource

__all__ = [
    "ANNOTATION_FORMAT",
    "DEPTH_FAR",
    "DEPTH_LEVELS",
    "DEPTH_NEAR",
    "GRID_SIZE",
    "VARIANTS",
    "AnnotationError",
    "AnnotationSegmenter",
    "Annotations",
    "CameraProjection",
    "CuratedEpisode",
    "CurationError",
    "CurationPipeline",
    "CurationRecord",
    "DemoEpisode",
    "DepthCodes",
    "Describer",
    "FrameLabels",
    "GoalSpec",
    "GripperSegmenter",
    "ImageTrack",
    "JumpOutlierFilter",
    "LabelConfig",
    "Locator",
    "ProjectedTrack",
    "Record",
    "RecordDataset",
    "RegraspSegmenter",
    "Retry",
    "RewindDataConfig",
    "Segment",
    "SegmentMedianFilter",
    "Segmenter",
    "TaskStructure",
    "TemplateDescriber",
    "TemplateLocator",
    "TrackSmoother",
    "TrackSource",
    "WriteSummary",
    "compose",
    "compute_labels",
    "default_smoother",
    "depth_from_codes",
    "discretise",
    "draw_plan",
    "episode_from_demo",
    "iter_records",
    "load_annotations",
    "parse_annotations",
    "quantise_depth",
    "read_hdf5_episodes",
    "reverse_actions",
    "task_structure_from_settings",
    "write_previews",
    "write_records",
]
