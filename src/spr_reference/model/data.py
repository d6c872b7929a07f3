"""Training samples: what the model learns from, where they come from, and how they become tensors.

A :class:`Sample` is one supervised query: the policy image (and optional wrist image), the
instruction, the target :class:`~progress_monitor.Plan` (count, subtasks, trajectory, depth) and
the continuous action chunk. A :class:`SampleSource` yields samples from a data folder; the
curation reader is adapted in :mod:`spr_reference.model.records`, and :func:`synthetic_samples`
makes small learnable ones for tests and benchmarks.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Final, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from progress_monitor import REWIND_INSTRUCTION, Plan, Point, Subtask
from spr_reference.model.errors import ModelError

__all__ = [
    "ActionStats",
    "Sample",
    "SampleSource",
    "check_sample",
    "synthetic_samples",
    "variant_plan",
]

_EDGES: Final = np.linspace(-1.0, 1.0, 256)


@dataclass(frozen=True)
class Sample:
    """One training query.

    Args:
        image: policy camera image ``(H, W, 3)`` uint8, in the orientation the policy sees.
        instruction: the instruction given at this query (``return to initial position`` for rewind data).
        plan: the target plan; its ``actions`` are ignored (see ``actions``).
        actions: the continuous target action chunk ``(K, 7)``.
        wrist_image: optional wrist camera image ``(H, W, 3)`` uint8.
        gripper_width: optional distance between the fingers at the frame, metres (proprioception).
        rewind: whether the sample comes from a reversed (rewind) demonstration.
        meta: free extras (demo id, frame) for messages.
    """

    image: NDArray[np.uint8]
    instruction: str
    plan: Plan
    actions: NDArray[np.float64]
    wrist_image: NDArray[np.uint8] | None = None
    gripper_width: float | None = None
    rewind: bool = False
    meta: dict[str, Any] = field(default_factory=dict)


@runtime_checkable
class SampleSource(Protocol):
    """Anything that yields the training samples stored under a folder."""

    def __call__(self, path: Path) -> Iterable[Sample]: ...


@dataclass(frozen=True)
class ActionStats:
    """Per-dimension action quantiles; ``mask[d]`` false leaves dimension ``d`` normalised.

    Example:
        >>> stats = ActionStats.fit(np.array([[0.0, -1.0], [1.0, 1.0]]))
        >>> stats.to_bins(np.array([[0.5, 1.0]])).tolist()
        [[127, 254]]
    """

    q01: tuple[float, ...]
    q99: tuple[float, ...]
    mask: tuple[bool, ...]

    @classmethod
    def fit(cls, actions: NDArray[np.float64], *, gripper_normalised: bool = True) -> ActionStats:
        """The 1st/99th percentiles of ``actions`` ``(N, D)``; the last dimension stays normalised."""
        actions = np.asarray(actions, dtype=np.float64).reshape(-1, np.shape(actions)[-1])
        if len(actions) == 0:
            raise ModelError("cannot fit action statistics on no actions")
        q01, q99 = np.quantile(actions, 0.01, axis=0), np.quantile(actions, 0.99, axis=0)
        mask = [True] * actions.shape[1]
        if gripper_normalised:
            mask[-1] = False
        return cls(tuple(map(float, q01)), tuple(map(float, q99)), tuple(mask))

    def to_bins(self, actions: NDArray[np.float64]) -> NDArray[np.int64]:
        """Bin indices ``0..254`` of continuous actions ``(K, D)``."""
        a = np.asarray(actions, dtype=np.float64)
        low, high, mask = np.array(self.q01), np.array(self.q99), np.array(self.mask)
        scale = np.where(high > low, high - low, 1.0)
        normalised = np.asarray(np.where(mask, 2.0 * (a - low) / scale - 1.0, a), dtype=np.float64)
        bins = np.digitize(np.clip(normalised, -1.0, 1.0), _EDGES) - 1
        return np.clip(bins, 0, 254).astype(np.int64)

    def to_dict(self) -> dict[str, list[Any]]:
        """JSON-ready statistics (the ``norm_stats`` layout ``ActionDecoder.from_norm_stats`` reads)."""
        return {"q01": list(self.q01), "q99": list(self.q99), "mask": list(self.mask)}

    @classmethod
    def from_dict(cls, data: dict[str, Sequence[Any]]) -> ActionStats:
        """Statistics from :meth:`to_dict` output."""
        return cls(
            tuple(map(float, data["q01"])), tuple(map(float, data["q99"])), tuple(map(bool, data["mask"]))
        )


def check_sample(
    sample: Sample,
    *,
    depth_tokens: int,
    wrist: bool,
    render_samples: int | None = None,
    gripper_width: bool = False,
) -> None:
    """Check that ``sample`` carries what a model with ``depth_tokens`` depth codes (a wrist camera,
    if ``wrist``; the gripper opening, if ``gripper_width``) learns from, in frames rendered as the
    model's are (``render_samples``).

    A model without depth tokens ignores a sample's depth codes; a model with them needs exactly
    ``depth_tokens`` codes in every sample's plan. A sample's frames are rendered with
    ``sample.meta["render_samples"]`` multisamples (absent: the scene's own, ``None``).

    Raises:
        ValueError: the number of depth codes differs, the wrist image or the gripper opening is
            missing (or not finite), or the frames' multisamples differ; the message names the
            expected and the actual value.
    """
    if depth_tokens:
        actual = 0 if sample.plan.depth is None else len(sample.plan.depth)
        if actual != depth_tokens:
            hint = "" if actual else " (curate demos recorded with `spr collect --depth`)"
            raise ValueError(
                f"the answer spec expects {depth_tokens} depth codes (model.answer.depth_tokens), "
                f"the sample's plan has {actual}{hint}"
            )
    if wrist and sample.wrist_image is None:
        raise ValueError(
            "the model config has wrist: true but the sample has no wrist image "
            "(curate demos recorded with `spr collect --wrist`, without --no-wrist)"
        )
    width = sample.gripper_width
    number = isinstance(width, (int, float, np.floating)) and not isinstance(width, bool)
    if gripper_width and not (number and np.isfinite(width)):
        raise ValueError(
            "the model config has gripper_width: true but the sample's gripper opening is "
            f"{sample.gripper_width!r} (curate the demos again: records curated before 2026-12-25 "
            "carry none; a source without finger positions gives none)"
        )
    recorded = sample.meta.get("render_samples")
    if recorded != render_samples:
        raise ValueError(
            f"the model config has render_samples: {render_samples} (model.render_samples) but the "
            f"sample's frames were rendered with {recorded} (`spr collect --render-samples`; None: the "
            "scene's own); set model.render_samples to the demos' value"
            + (
                ", or curate the demo file again (records curated by an earlier version carry no "
                "value, whatever their frames)"
                if recorded is None
                else ""
            )
        )


def variant_plan(plan: Plan, variant: str, *, depth: bool = False) -> Plan:
    """The target plan of ``plan`` for one ablation variant.

    - ``full`` and ``no_rewind``: count, described subtasks, trajectory;
    - ``no_semantics``: count, points-only subtasks, trajectory;
    - ``baseline`` (MolmoAct-style): only a trajectory, from the current gripper point straight
      to the *final* subtask point (as many points as the original, at least 2).

    Args:
        plan: the curated target.
        variant: one of ``full``, ``no_rewind``, ``no_semantics``, ``baseline``.
        depth: keep the depth codes.
    """
    keep_depth = plan.depth if depth else None
    if variant in ("full", "no_rewind"):
        return Plan(count=plan.count, subtasks=plan.subtasks, trajectory=plan.trajectory, depth=keep_depth)
    if variant == "no_semantics":
        subtasks = None if plan.subtasks is None else tuple(Subtask(None, s.point) for s in plan.subtasks)
        return Plan(count=plan.count, subtasks=subtasks, trajectory=plan.trajectory, depth=keep_depth)
    if variant == "baseline":
        trajectory = plan.trajectory
        if plan.subtasks and trajectory:
            start, goal = np.array(trajectory[0], float), np.array(plan.subtasks[-1].point, float)
            n = max(2, len(trajectory))
            points = [start + (goal - start) * t for t in np.linspace(0.0, 1.0, n)]
            trajectory = tuple(Point(round(float(p[0])), round(float(p[1]))) for p in points)
        return Plan(trajectory=trajectory, depth=keep_depth)
    raise ModelError(
        f"variant must be one of baseline, full, no_rewind, no_semantics, actual value: {variant!r}"
    )


_COLOURS: Final = {"red": (220, 40, 40), "green": (40, 200, 60), "blue": (50, 80, 230)}


def synthetic_samples(
    n: int, *, image_size: int = 128, chunk: int = 8, rng: np.random.Generator, rewind_fraction: float = 0.2
) -> list[Sample]:
    """Small learnable samples: a coloured cube and a target pad, a gripper dot, a 2-step plan.

    The plan is ``pick up the <colour> cube`` at the cube and ``place it on the pad`` at the pad
    (or only the second subtask once picked); the trajectory runs from the gripper dot to the next
    point, and the actions point the same way. Rewind samples head back to the image centre.

    Args:
        n: number of samples.
        image_size: side of the square images.
        chunk: action rows per sample.
        rng: the random generator (the only source of randomness).
        rewind_fraction: share of rewind samples.
    """
    out = []
    for i in range(n):
        img = np.full((image_size, image_size, 3), 90, dtype=np.uint8)
        colour = str(rng.choice(list(_COLOURS)))
        cube, pad, grip = (rng.integers(16, 240, size=2) for _ in range(3))
        scale = image_size / 256
        for centre, rgb, half in (
            (pad, (230, 230, 230), 10),
            (cube, _COLOURS[colour], 7),
            (grip, (20, 20, 20), 4),
        ):
            cx, cy = (centre * scale).astype(int)
            h = max(1, int(half * scale))
            img[max(0, cy - h) : cy + h, max(0, cx - h) : cx + h] = rgb
        rewind = bool(rng.random() < rewind_fraction)
        picked = bool(rng.random() < 0.5)
        goals = [Subtask(f"pick up the {colour} cube", Point(*map(int, cube))),
                 Subtask("place it on the pad", Point(*map(int, pad)))]  # fmt: skip
        if rewind:
            instruction, goals = (
                REWIND_INSTRUCTION,
                [Subtask(REWIND_INSTRUCTION, Point(128, 128))],
            )
        else:
            instruction = f"put the {colour} cube on the pad"
            goals = goals[1:] if picked else goals
        target = np.array(goals[0].point, dtype=float)
        steps = int(rng.integers(2, 6))
        traj = tuple(Point(*map(int, np.round(grip + (target - grip) * t))) for t in np.linspace(0, 1, steps))
        direction = (target - grip) / 256.0
        actions = np.zeros((chunk, 7))
        actions[:, 0], actions[:, 1] = direction[0], -direction[1]
        actions[:, 2] = rng.normal(0.0, 0.05, size=chunk)
        actions[:, 6] = 1.0 if picked and not rewind else -1.0
        plan = Plan(count=len(goals), subtasks=tuple(goals), trajectory=traj)
        out.append(Sample(img, instruction, plan, actions, rewind=rewind, meta={"index": i}))
    return out
