"""The curation pipeline: segment, describe, track, smooth, label, and add rewind data.

Example:
    >>> import numpy as np
    >>> from spr_reference.curation.episode import DemoEpisode, GoalSpec, TaskStructure
    >>> grip = np.r_[-np.ones(10), np.ones(10), -np.ones(10)]
    >>> ep = DemoEpisode("demo_0", "put the bowl on the plate", np.c_[np.zeros((30, 6)), grip],
    ...              grip_pixels=np.c_[np.linspace(10, 200, 30), np.full(30, 80.0)],
    ...              task=TaskStructure((GoalSpec("on", "bowl", "plate"),)))
    >>> curated = CurationPipeline().curate(ep)
    >>> [s.description for s in curated.segments]
    ['pick up the bowl', 'place it on the plate']
    >>> curated.records()[0].text[:52]
    'The number of subtasks is 2. The subtask goals are: '
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from progress_monitor import Plan, PlanError, format_plan
from spr_reference.curation.depth import DepthCodes
from spr_reference.curation.descriptions import Describer, TemplateDescriber
from spr_reference.curation.episode import DemoEpisode
from spr_reference.curation.errors import CurationError
from spr_reference.curation.labels import FrameLabels, LabelConfig, compute_labels
from spr_reference.curation.regrasp import (
    RegraspSegmenter,
    initial_ends,
    labels_with_retries,
    retry_boundaries,
)
from spr_reference.curation.rewind import RewindDataConfig, rewind_labels
from spr_reference.curation.segmentation import Segment, Segmenter, check_segments
from spr_reference.curation.smoothing import (
    JumpOutlierFilter,
    SegmentMedianFilter,
    TrackSmoother,
    compose,
    discretise,
    fill_missing,
)
from spr_reference.curation.track import ProjectedTrack, TrackSource

__all__ = ["CuratedEpisode", "CurationPipeline", "CurationRecord", "default_smoother", "forced_actions"]


def forced_actions(meta: dict[str, Any]) -> range | None:
    """The action indices a recovery demo's fault overrode: not the expert's commands.

    ``spr collect --faults`` records the executed actions, and a ``drop_object`` fault forces the
    gripper open for ``duration`` steps from the step it fired (``meta["fault"]``: its ``step``
    and ``spec``), whatever the expert commanded. Other faults (a knock, a push, a blocked arm)
    move the world or the arm, not the recorded commands: ``None``, as for a demo without a fault.

    Example:
        >>> forced_actions({"fault": {"step": 40, "spec": {"kind": "drop_object", "duration": 25}}})
        range(40, 65)
        >>> forced_actions({"fault": {"step": 10, "spec": {"kind": "knock_object"}}}) is None
        True
    """
    fault = meta.get("fault")
    if not isinstance(fault, dict) or fault.get("step") is None:
        return None
    spec = fault.get("spec") or {}
    if spec.get("kind") != "drop_object":
        return None
    start = int(fault["step"])
    return range(start, start + int(spec["duration"]))


def default_smoother() -> TrackSmoother:
    """Outliers interpolated (window 7), then a 3-frame median filter inside each subtask."""
    return compose([JumpOutlierFilter(), SegmentMedianFilter(3)])


@dataclass(frozen=True, slots=True)
class CurationRecord:
    """One training example: which frame, what the model reads, what it must answer.

    Attributes:
        demo: demonstration id.
        frame: source frame index (the image shown).
        kind: ``"forward"`` or ``"rewind"``.
        step: index of the example in its sequence (equals ``frame`` for forward data).
        instruction: the instruction the model reads.
        text: the target answer, written by :func:`progress_monitor.format_plan`.
        plan: the structured labels (``parse_plan(text) == plan``).
        action_valid: real (unpadded) rows of the action chunk.
        actions: the ``(K, 7)`` action chunk (rounded, padded), also when the text leaves it out.
    """

    demo: str
    frame: int
    kind: str
    step: int
    instruction: str
    text: str
    plan: Plan
    action_valid: int
    actions: tuple[tuple[float, ...], ...]


@dataclass(frozen=True)
class CuratedEpisode:
    """Everything the pipeline derived from one demonstration.

    ``depth_codes`` is ``(T, G * G)`` (the depth codes of every source frame) when the episode has
    depth maps and the pipeline quantises them, else ``None``; each record's plan carries the codes
    of its own frame (a rewind record, those of the frame it shows). ``forced`` holds the actions
    a fault overrode (:func:`forced_actions`): no forward record's action chunk contains one, so a
    model never learns a fault's command as the expert's.
    """

    episode: DemoEpisode
    segments: tuple[Segment, ...]
    track: NDArray[np.float64]
    points: NDArray[np.int64]
    forward: FrameLabels
    rewind: FrameLabels | None
    rewind_instruction: str
    depth_codes: NDArray[np.int64] | None = None
    forced: range | None = None

    def records(self) -> list[CurationRecord]:
        """Forward then rewind records, each with its text and plan (forward: without the frames
        whose action chunk holds a forced action)."""
        out = self._records(self.forward, "forward", self.episode.instruction)
        if (forced := self.forced) is not None:
            out = [r for r in out if not (r.frame < forced.stop and r.frame + r.action_valid > forced.start)]
        if self.rewind is not None:
            out += self._records(self.rewind, "rewind", self.rewind_instruction)
        return out

    def _records(self, labels: FrameLabels, kind: str, instruction: str) -> list[CurationRecord]:
        demo = self.episode.demo_id
        try:
            plans = labels.plans()
        except PlanError as err:
            bad = _first_bad_frame(labels)
            raise CurationError(f"{kind} labels are invalid: {err}", demo=demo, frame=bad) from None
        frames = labels.frames.tolist()
        valid = labels.action_valid.tolist()
        chunks = labels.actions.tolist()
        if self.depth_codes is not None:
            codes = self.depth_codes.tolist()
            plans = [replace(plan, depth=tuple(codes[f])) for plan, f in zip(plans, frames, strict=True)]
        return [
            CurationRecord(
                demo,
                frames[i],
                kind,
                i,
                instruction,
                format_plan(plan),
                plan,
                valid[i],
                tuple(tuple(row) for row in chunks[i]),
            )
            for i, plan in enumerate(plans)
        ]


def _first_bad_frame(labels: FrameLabels) -> int | None:
    for i in range(len(labels)):
        one = FrameLabels(
            labels.frames[i : i + 1],
            labels.count[i : i + 1],
            labels.first[i : i + 1],
            labels.subtask_points,
            labels.descriptions,
            labels.trajectory[i : i + 1],
            labels.trajectory_length[i : i + 1],
            labels.actions[i : i + 1],
            labels.action_valid[i : i + 1],
            labels.config,
        )
        try:
            one.plans()
        except PlanError:
            return int(labels.frames[i])
    return None


@dataclass(frozen=True)
class CurationPipeline:
    """Composed curation strategies; every step is replaceable.

    Args:
        segmenter: where subtasks complete (default: debounced gripper transitions, failed
            grasp attempts folded into the subtask they retry).
        describer: what each subtask is called (default: task templates; annotations win).
        track_source: the gripper's grid track (default: the exact projection).
        smoother: track cleaning (default: :func:`default_smoother`).
        labels: label settings (chunk size, variant...).
        rewind: rewind-data settings, or ``None`` for no rewind data.
        depth: how depth maps become each plan's depth codes, or ``None`` for no depth codes;
            applies only to episodes that have ``depth`` (others curate exactly as without it).
    """

    segmenter: Segmenter = field(default_factory=RegraspSegmenter)
    describer: Describer = field(default_factory=TemplateDescriber)
    track_source: TrackSource = field(default_factory=ProjectedTrack)
    smoother: TrackSmoother = field(default_factory=default_smoother)
    labels: LabelConfig = field(default_factory=LabelConfig)
    rewind: RewindDataConfig | None = field(default_factory=RewindDataConfig)
    depth: DepthCodes | None = field(default_factory=DepthCodes)

    def curate(self, episode: DemoEpisode) -> CuratedEpisode:
        """Run every step on ``episode``; errors are :class:`CurationError` naming the demo (and frame)."""
        demo = episode.demo_id
        segments = self.segmenter.segment(episode)
        check_segments(segments, episode.length, demo)
        if self.labels.variant == "full":
            segments = self.describer.describe(episode, segments)
        ends = np.array([s.end for s in segments], dtype=np.int64)
        retried = any(s.retries for s in segments)
        raw = np.asarray(self.track_source.track(episode), dtype=np.float64)
        if raw.shape != (episode.length, 2):
            raise CurationError(
                f"the track must have shape ({episode.length}, 2), actual: {raw.shape}", demo=demo
            )
        try:
            bounds = retry_boundaries(segments) if retried else ends
            parts = np.searchsorted(bounds, np.arange(episode.length), side="left")
            track = self.smoother.smooth(fill_missing(raw), parts)
        except ValueError as err:
            raise CurationError(f"gripper track: {err}", demo=demo) from None
        points = discretise(track)
        descriptions = tuple(s.description for s in segments)
        baseline = self.labels.variant == "baseline"
        if retried:  # re-grasps: the count rises again where a failed attempt lost the object
            forward = labels_with_retries(points, segments, episode.actions, self.labels, baseline=baseline)
            ends = initial_ends(segments)  # the rewind plays back the approach to the first attempt
        else:
            trajectory_ends = ends[-1:] if baseline else ends
            forward = compute_labels(
                points, ends, descriptions, episode.actions, self.labels, trajectory_ends=trajectory_ends
            )
        rewind = None
        if self.rewind is not None:
            rewind = rewind_labels(points, ends, descriptions, episode.actions, self.labels, self.rewind)
        instruction = self.rewind.instruction if self.rewind is not None else ""
        codes = None
        if self.depth is not None and episode.depth is not None:
            try:
                codes = self.depth.codes(episode.depth)
            except ValueError as err:
                raise CurationError(f"depth codes: {err}", demo=demo) from None
        forced = forced_actions(episode.meta)
        return CuratedEpisode(episode, segments, track, points, forward, rewind, instruction, codes, forced)

    def describe(self) -> dict[str, Any]:
        """A JSON-ready description of the settings (recorded in the output manifest)."""
        return {
            "segmenter": repr(self.segmenter),
            "describer": repr(self.describer),
            "track_source": repr(self.track_source),
            "smoother": repr(self.smoother),
            "labels": repr(self.labels),
            "rewind": repr(self.rewind),
            "depth": repr(self.depth),
        }
