"""Resuming a results folder: refuse recorded episodes that are not the episodes asked for.

A job id (``task|suite|policy|episode`` and its ``|fresh``/``|samplesN`` suffixes) does not name
the step limit, the image size, the run seed, the preset, a named monitor config's content or
the checkpoint bytes, so a folder resumed with another ``--steps-factor`` would count its old
rows as done and report them as the new run. :func:`resumable_records` compares every recorded
row that a planned job would skip with that job on the fields that fix the episode
(:data:`COMPARED`) and raises :class:`ResumeMismatchError` before anything runs.

A field a row lacks (rows written before it existed, a row that crashed before it was known) is
unknown, not a mismatch. The preset is compared only where it sets the monitor (a monitored
policy without a named config); the checkpoint is compared by its bytes (``checkpoint_sha256``,
when both the row and the planned file know them), never by its folder's path.

Example:
    >>> from pathlib import Path
    >>> resumable_records([], [], Path("results"))
    []
"""

from __future__ import annotations

import json
from collections.abc import Iterator, Mapping, Sequence
from contextlib import suppress
from pathlib import Path
from typing import Any, Final

from spr_reference.eval.episode import EpisodeJob
from spr_reference.model.checkpoint_files import file_sha256

__all__ = ["COMPARED", "ResumeMismatchError", "planned_fields", "resumable_records", "row_mismatch"]

COMPARED: Final[dict[str, str]] = {
    "max_steps": "--max-steps/--steps-factor",
    "image_size": "--image-size",
    "seed": "--seed",
    "init_states": "--init-states",
    "render_samples": "--render-samples",
    "preset": "--preset",
    "monitor_config": "--monitor-config",
    "checkpoint_sha256": "--checkpoints",
}
"""The fields compared, each with the option that sets it (``seed``: the episode's, from ``--seed``)."""

_UNKNOWN_WHEN_NONE: Final = frozenset({"checkpoint_sha256"})


class ResumeMismatchError(ValueError):
    """Recorded episodes in ``out`` differ from the planned jobs that would skip them.

    Attributes:
        out: the results folder.
        job_id: the first mismatching job (in the planned order).
        field: the field that differs (``monitor_config.<key>`` for a named config's content).
        recorded: the row's value.
        planned: the planned job's value.
        count: how many recorded rows differ from their planned job.
    """

    def __init__(self, out: Path, job_id: str, field: str, recorded: Any, planned: Any, count: int) -> None:
        self.out, self.job_id, self.field = out, job_id, field
        self.recorded, self.planned, self.count = recorded, planned, count
        option = COMPARED[field.partition(".")[0]]
        rows = "1 recorded episode is" if count == 1 else f"{count} recorded episodes are"
        them = "it" if count == 1 else "them"
        super().__init__(
            f"{out}: {rows} not the run asked for (resuming would report {them} as its own); "
            f"the first, {job_id!r}, was recorded with {field} {recorded!r} where this run plans "
            f"{planned!r} (set by {option}); pass another --out, or the settings the folder was "
            "recorded with"
        )


def _named_content(name: str, config: Mapping[str, Any]) -> dict[str, Any]:
    """A named config as a row records it, its fields completed with today's defaults."""
    from pydantic import ValidationError

    from progress_monitor import MonitorConfig

    body = {k: v for k, v in config.items() if k != "name"}
    with suppress(ValidationError):  # a field that no longer exists: compare the text as recorded
        body = MonitorConfig.model_validate(body).model_dump(mode="json")
    return {"name": name, **body}


def _spec(job: EpisodeJob) -> Any:
    """The policy the job resolves to, as its worker will resolve it."""
    from progress_monitor import MonitorConfig
    from spr_reference.eval.policies import resolve_policy
    from spr_reference.eval.suites import suite_setup

    named = {}
    if job.monitor_config is not None:
        named[job.monitor_config[0]] = MonitorConfig.model_validate_json(job.monitor_config[1])
    model_task = suite_setup(job.suite, job.task, episode=0, seed=0).model_task
    return resolve_policy(job.policy, model_task, checkpoints=job.checkpoints, monitor_configs=named)


def planned_fields(job: EpisodeJob, spec: Any | None = None) -> dict[str, Any]:
    """The compared fields of a planned job, as its record will hold them.

    ``preset`` is left out where it sets nothing (no monitor, or a named config), and
    ``checkpoint_sha256`` where the policy has no checkpoint file (the expert).

    Args:
        job: the planned job.
        spec: its resolved :class:`~spr_reference.eval.policies.PolicySpec` (default: resolved here).
    """
    spec = _spec(job) if spec is None else spec
    fields: dict[str, Any] = {
        "max_steps": job.max_steps,
        "image_size": job.image_size,
        "seed": job.seed,
        "init_states": job.init_states,
        "render_samples": job.render_samples,
        "monitor_config": None,
    }
    if spec.monitor_mode is not None and spec.config is None:
        fields["preset"] = job.preset
    if job.monitor_config is not None:
        name, text = job.monitor_config
        fields["monitor_config"] = _named_content(name, json.loads(text))
    if spec.checkpoint is not None:
        fields["checkpoint_sha256"] = file_sha256(spec.checkpoint)
    return fields


def _leaves(value: Any, prefix: str) -> Iterator[tuple[str, Any]]:
    """``(dotted path, value)`` of every leaf (list items by index: ``detectors.0.window``)."""
    items = (
        value.items() if isinstance(value, dict) else enumerate(value) if isinstance(value, list) else None
    )
    if items is not None and value:
        for key, item in items:
            yield from _leaves(item, f"{prefix}.{key}")
    else:
        yield prefix, value


def _config_difference(recorded: Any, planned: Any) -> tuple[str, Any, Any] | None:
    """The first differing key of two named configs (``monitor_config.<key>``), or ``None``."""
    if recorded is None or planned is None or not isinstance(recorded, dict):
        if recorded == planned:
            return None
        show = [v.get("name") if isinstance(v, dict) else v for v in (recorded, planned)]
        return "monitor_config", show[0], show[1]
    old = dict(_leaves(_named_content(str(recorded.get("name")), recorded), "monitor_config"))
    new = dict(_leaves(planned, "monitor_config"))
    for key in (*new, *(k for k in old if k not in new)):
        if old.get(key, "<absent>") != new.get(key, "<absent>"):
            return key, old.get(key, "<absent>"), new.get(key, "<absent>")
    return None


def row_mismatch(record: Mapping[str, Any], planned: Mapping[str, Any]) -> tuple[str, Any, Any] | None:
    """The first compared field where ``record`` differs from ``planned``: ``(field, recorded, planned)``.

    A field missing from either side (or ``None`` in the row, for the checkpoint hash) is unknown.

    Example:
        >>> row_mismatch({"max_steps": 150, "seed": 3}, {"max_steps": 300, "seed": 3})
        ('max_steps', 150, 300)
        >>> row_mismatch({"seed": 3}, {"max_steps": 300, "seed": 3}) is None
        True
    """
    for field in COMPARED:
        if field not in record or field not in planned:
            continue
        recorded, wanted = record[field], planned[field]
        if field in _UNKNOWN_WHEN_NONE and recorded is None:
            continue
        if field == "monitor_config":
            difference = _config_difference(recorded, wanted)
            if difference is not None:
                return difference
        elif recorded != wanted:
            return field, recorded, wanted
    return None


def resumable_records(
    jobs: Sequence[EpisodeJob],
    records: Sequence[dict[str, Any]],
    out: str | Path,
    *,
    retry_crashed: bool = False,
    report_only: bool = False,
) -> list[dict[str, Any]]:
    """The recorded rows the run counts as its own, checked against its jobs.

    Args:
        jobs: the planned jobs (:func:`~spr_reference.eval.run.plan_jobs`).
        records: the folder's rows (:func:`~spr_reference.eval.run.load_records`).
        out: the results folder (named in the error).
        retry_crashed: crashed rows will run again (they are neither skipped nor checked).
        report_only: every row of a planned job is reported, crashed ones included.

    Returns:
        The newest row of each planned job that the run skips (or, with ``report_only``, reports),
        in the order of ``records``.

    Raises:
        ResumeMismatchError: a row differs from its planned job on a field of :data:`COMPARED`.
    """
    out = Path(out)
    by_id = {r["job_id"]: r for r in records}
    kept = set()
    specs: dict[tuple[str, str, str, str | None, tuple[str, str] | None], Any] = {}
    first: tuple[str, str, Any, Any] | None = None
    count = 0
    for job in jobs:
        row = by_id.get(job.job_id)
        if row is None or (retry_crashed and not report_only and row.get("status") != "ok"):
            continue
        kept.add(job.job_id)
        key = (job.task, job.suite, job.policy, job.checkpoints, job.monitor_config)
        if key not in specs:
            specs[key] = _spec(job)
        difference = row_mismatch(row, planned_fields(job, specs[key]))
        if difference is not None:
            count += 1
            first = first or (job.job_id, *difference)
    if first is not None:
        raise ResumeMismatchError(out, *first, count)
    return [r for r in by_id.values() if r["job_id"] in kept]
