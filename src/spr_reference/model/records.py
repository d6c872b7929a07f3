"""Adapter from the curation records (:mod:`spr_reference.curation.records`) to training samples.

The curated target text writes the action chunk as numbers; the model writes it as ``<ACT_k>``
bins of the dataset's own q01/q99 statistics, so the adapter takes the continuous chunk from the
structured labels (``Record.actions``, or ``plan.actions`` in older folders) and keeps the rest
of the plan as the target: the count, subtasks, trajectory and, when the demos were recorded with
depth (``spr collect --depth``, ``spr curate --depth-grid G``), the ``G * G`` depth codes. The wrist
frame (``spr collect --wrist``) becomes ``Sample.wrist_image`` when the folder stores one, and the
record's finger distance ``Sample.gripper_width``.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np

from progress_monitor import Plan
from spr_reference.model.data import Sample
from spr_reference.model.errors import ModelError

__all__ = ["load_samples", "samples_from_records"]


def samples_from_records(path: str | Path) -> Iterator[Sample]:
    """The samples of a curated records folder (``spr curate`` output), in record order.

    Raises:
        ModelError: the folder is not a records folder, or a record has no image or no actions.
    """
    try:
        from spr_reference.curation.errors import CurationError
        from spr_reference.curation.records import RecordDataset
    except ImportError as err:  # pragma: no cover - the curation package ships with this one
        raise ModelError(f"the curation package is needed to read records: {err}") from None
    try:
        dataset = RecordDataset(path)
    except (CurationError, OSError) as err:
        raise ModelError(f"cannot read records from {str(path)!r}: {err}") from None
    for i in range(len(dataset)):
        rec = dataset[i]
        where = f"record {i} (demo {rec.demo}, frame {rec.frame}) of {path}"
        if rec.image is None:
            raise ModelError(
                f"{where} has no image: its demos were recorded without images (spr collect "
                "--image-size 0); record them with --image-size 128 (the default) and curate again"
            )
        actions = getattr(rec, "actions", None)  # the labels' chunk (always written since format 1.x)
        if actions is None:
            actions = rec.plan.actions
        if actions is None:
            raise ModelError(f"{where} has no actions: curate without --no-text-actions")
        plan = Plan(count=rec.plan.count, subtasks=rec.plan.subtasks, trajectory=rec.plan.trajectory,
                    depth=rec.plan.depth)  # fmt: skip
        wrist = getattr(rec, "wrist_image", None)
        meta = {"demo": rec.demo, "frame": rec.frame, "kind": rec.kind}
        if rec.meta.get("render_samples") is not None:  # frames without the scene's own multisampling
            meta["render_samples"] = rec.meta["render_samples"]
        yield Sample(
            image=np.asarray(rec.image, dtype=np.uint8),
            wrist_image=None if wrist is None else np.asarray(wrist, dtype=np.uint8),
            gripper_width=getattr(rec, "gripper_width", None),
            instruction=rec.instruction,
            plan=plan,
            actions=np.asarray(actions, dtype=np.float64),
            rewind=rec.kind == "rewind",
            meta=meta,
        )


def load_samples(path: str | Path) -> list[Sample]:
    """All samples of a records folder (the default :class:`~spr_reference.model.data.SampleSource`)."""
    return list(samples_from_records(path))
