"""Sharded training records on disk: writing (atomic, resumable) and reading.

Layout of an output folder (``FORMAT = "spr-records"``, version 1)::

    out/
      manifest.json         format, version, settings, per shard: demos, records, files (bytes, sha256)
      shard-00000.jsonl     one JSON object per record (see below), in row order
      shard-00000.images.npy  images: (N, H, W, 3) uint8, row i = line i of the JSONL (only when
                              the demos have frames); a plain ``.npy`` so readers memory-map it
      shard-00000.wrist.npy   wrist images: (N, H, W, 3) uint8, row i = line i (only when the demos
                              have wrist frames and ``wrist=True``); memory-mapped as well

A JSONL record: ``row``, ``demo``, ``frame`` (source frame of the image), ``kind`` (``"forward"`` or
``"rewind"``), ``step`` (index in its sequence), ``instruction``, ``text`` (the target answer,
``format_plan`` output), ``plan`` (``Plan.to_dict()``: the structured labels), ``actions`` (the
``K x 7`` chunk, also when the text leaves it out), ``action_valid`` (real rows of the chunk; the
rest is padding), ``meta`` (the episode's extras) and ``gripper_width`` (the distance between the
fingers at the record's frame, metres; ``null`` when the demo has none). When the demos have
depth maps, ``plan.depth`` (and the text's ``<DEPTH_START>...<DEPTH_END>`` sentence) holds the
``G * G`` depth codes of the record's frame (:mod:`spr_reference.curation.depth`); otherwise it is ``null``.

Shard ``s`` holds demos ``s * demos_per_shard .. (s + 1) * demos_per_shard - 1`` of the input. Each
shard file is written to a temporary name and moved into place with ``os.replace``; the manifest is
rewritten (atomically) after every shard, so an interrupted run leaves only complete, listed shards.
A rerun skips every shard the manifest lists whose files still match their size and hash, and
refuses to mix settings: a folder written with other settings raises :class:`CurationError`.

Over 400 lines: the writer, the manifest checks and the reader are one on-disk format, described
once above; split apart, a change to the layout would have to be made in three places.
"""

from __future__ import annotations

import hashlib
import io
import json
import logging
import os
import re
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import numpy as np
from numpy.typing import NDArray

from progress_monitor import Plan
from progress_monitor.atomic import atomic_write, remove_stale_temps
from spr_reference.curation.episode import DemoEpisode
from spr_reference.curation.errors import CurationError
from spr_reference.curation.pipeline import CurationPipeline

__all__ = [
    "FORMAT",
    "FORMAT_VERSION",
    "MANIFEST",
    "Record",
    "RecordDataset",
    "WriteSummary",
    "iter_records",
    "read_manifest",
    "write_records",
]

FORMAT: Final = "spr-records"
FORMAT_VERSION: Final = 1
MANIFEST: Final = "manifest.json"
_SHARD_NAME: Final = re.compile(r"shard-\d{5}")
_SHARD_FILE: Final = re.compile(r"shard-\d{5}\.(?:jsonl|images\.npy|wrist\.npy)")
_log = logging.getLogger("spr.curate")


@dataclass(frozen=True, slots=True)
class WriteSummary:
    """What :func:`write_records` did.

    Attributes:
        written: shards written by this call.
        skipped: shards already complete (resumed).
        records: records written by this call.
        skipped_demos: demos left out (``skip_bad_demos``), over all shards.
    """

    written: int
    skipped: int
    records: int
    skipped_demos: tuple[str, ...] = ()


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _atomic_write(path: Path, payload: bytes) -> dict[str, Any]:
    atomic_write(path, payload)
    return {"bytes": len(payload), "sha256": hashlib.sha256(payload).hexdigest()}


def _manifest_problem(data: Any) -> str | None:
    """What is wrong with a manifest's layout; every file it names must be a shard file of ours.

    A tampered manifest must never make a reader or a rerun touch a file outside the folder: shard
    names are ``shard-NNNNN`` and file names that shard's own (no separator, no ``..``).
    """
    if not isinstance(data, dict) or data.get("format") != FORMAT or data.get("version") != FORMAT_VERSION:
        return f"not an {FORMAT} v{FORMAT_VERSION} manifest"
    shards = data.get("shards")
    if not isinstance(shards, dict) or not isinstance(data.get("settings"), dict):
        return "'shards' and 'settings' must be JSON objects"
    for name, entry in shards.items():
        if _SHARD_NAME.fullmatch(name) is None:
            return f"unexpected shard name {name!r} (expected shard-NNNNN)"
        files = entry.get("files") if isinstance(entry, dict) else None
        if not isinstance(files, dict):
            return f"shard {name!r}: 'files' must be a JSON object"
        for file, info in files.items():
            if not isinstance(file, str) or _SHARD_FILE.fullmatch(file) is None or not file.startswith(name):
                return f"shard {name!r} names a file that is not one of its own: {file!r}"
            if not isinstance(info, dict) or not isinstance(info.get("bytes"), int):
                return f"shard {name!r}: file {file!r} needs 'bytes' and 'sha256'"
            if not isinstance(info.get("sha256"), str):
                return f"shard {name!r}: file {file!r} needs 'bytes' and 'sha256'"
    return None


def read_manifest(out: str | os.PathLike[str]) -> dict[str, Any] | None:
    """The manifest of records folder ``out``, validated; ``None`` when there is none.

    Raises:
        CurationError: the manifest is unreadable, of another format, or names a file that is not
            one of the folder's own shard files.
    """
    path = Path(out) / MANIFEST
    if not path.is_file():
        return None
    try:
        data = json.loads(path.read_bytes().decode("utf-8"))
    except (ValueError, RecursionError) as err:  # bad UTF-8 or JSON
        raise CurationError(f"{path}: the manifest is not valid JSON ({err})") from None
    problem = _manifest_problem(data)
    if problem is not None:
        raise CurationError(f"{path}: {problem}")
    return dict(data)


def _shard_complete(out: Path, entry: dict[str, Any], demos: list[str]) -> bool:
    if entry.get("demos") != demos:
        return False
    for name, info in entry.get("files", {}).items():
        path = out / name
        if not path.is_file() or path.stat().st_size != info["bytes"] or _sha256(path) != info["sha256"]:
            return False
    return True


def write_records(
    episodes: Sequence[DemoEpisode],
    out_dir: str | os.PathLike[str],
    pipeline: CurationPipeline,
    *,
    settings: dict[str, Any],
    demos_per_shard: int = 8,
    progress: bool = True,
    skip_bad_demos: bool = False,
    wrist: bool = True,
) -> WriteSummary:
    """Curate ``episodes`` into shards under ``out_dir``, resuming a previous run.

    Args:
        episodes: the demonstrations, in a fixed order (it decides the shards); a lazy sequence
            with ``demo_ids`` (:class:`~spr_reference.curation.sources.LazyEpisodes`) streams,
            loading a demo only when its shard is written.
        out_dir: output folder (created).
        pipeline: the curation pipeline.
        settings: JSON-ready settings that must match to resume (recorded in the manifest).
        demos_per_shard: demonstrations per shard.
        progress: show a tqdm progress bar.
        skip_bad_demos: leave out a demo that cannot be curated (logged, and listed under the shard's
            ``skipped`` in the manifest) instead of raising.
        wrist: store the episodes' wrist frames (when they have them) in ``shard-00000.wrist.npy``
            (one file per shard).

    Raises:
        CurationError: a demo cannot be curated (the message names demo and frame), or the folder
            holds records written with other settings.
    """
    from tqdm import tqdm

    if demos_per_shard < 1:
        raise ValueError(f"demos_per_shard must be >= 1, actual value: {demos_per_shard}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    settings = json.loads(json.dumps({**settings, "demos_per_shard": demos_per_shard}))
    manifest = read_manifest(out)
    for stale in remove_stale_temps(out):
        _log.info("removed %s (left by an interrupted run)", stale)
    if manifest is not None and manifest.get("settings") != settings:
        raise CurationError(
            f"{out} holds records written with other settings ({manifest.get('settings')}); "
            "use a new output folder or --overwrite"
        )
    if manifest is None:
        manifest = {"format": FORMAT, "version": FORMAT_VERSION, "settings": settings, "shards": {}}
    n_shards = (len(episodes) + demos_per_shard - 1) // demos_per_shard
    written = skipped = records = 0
    bar = tqdm(total=len(episodes), desc="curate", unit="demo", disable=not progress)

    def resumed(batch: Sequence[DemoEpisode]) -> None:
        nonlocal skipped
        skipped += 1
        bar.update(len(batch))
        bar.set_postfix(shards=f"{written} new, {skipped} resumed")

    for name, batch, demos in pending_shards(episodes, demos_per_shard, out, manifest, resumed):
        lines: list[str] = []
        images: list[NDArray[np.uint8]] = []
        wrists: list[NDArray[np.uint8]] = []
        skipped_demos: dict[str, str] = {}
        for episode in batch:
            try:
                curated = pipeline.curate(episode).records()
            except CurationError as err:
                if not skip_bad_demos:
                    raise
                _log.warning("skipped: %s", err)
                skipped_demos[episode.demo_id] = str(err)
                bar.update(1)
                continue
            for rec in curated:
                row = {
                    "row": len(lines),
                    "demo": rec.demo,
                    "frame": rec.frame,
                    "kind": rec.kind,
                    "step": rec.step,
                    "instruction": rec.instruction,
                    "text": rec.text,
                    "plan": rec.plan.to_dict(),
                    "action_valid": rec.action_valid,
                    "actions": [list(row) for row in rec.actions],
                    "meta": episode.meta,
                    "gripper_width": (
                        None if episode.gripper_width is None else float(episode.gripper_width[rec.frame])
                    ),
                }
                try:
                    lines.append(json.dumps(row, sort_keys=True))
                except TypeError as err:
                    raise CurationError(f"meta is not JSON-serialisable: {err}", demo=rec.demo) from None
                if episode.frames is not None:
                    images.append(episode.frames[rec.frame])
                if wrist and episode.wrist_frames is not None:
                    wrists.append(episode.wrist_frames[rec.frame])
            bar.update(1)
        if images and len(images) != len(lines):
            raise CurationError(f"shard {name} mixes demos with and without frames", demo=demos[0])
        if wrists and len(wrists) != len(lines):
            raise CurationError(f"shard {name} mixes demos with and without wrist frames", demo=demos[0])
        files = {f"{name}.jsonl": _atomic_write(out / f"{name}.jsonl", _jsonl(lines))}
        for suffix, stack in (("images", images), ("wrist", wrists)):
            if stack:
                buffer = io.BytesIO()
                np.save(buffer, np.stack(stack))
                files[f"{name}.{suffix}.npy"] = _atomic_write(out / f"{name}.{suffix}.npy", buffer.getvalue())
        manifest["shards"][name] = {
            "demos": demos,
            "records": len(lines),
            "files": files,
            "skipped": skipped_demos,
        }
        text = json.dumps(manifest, indent=1, sort_keys=True)
        _atomic_write(out / MANIFEST, text.encode())
        written += 1
        records += len(lines)
        bar.set_postfix(shards=f"{written} new, {skipped} resumed")
    bar.close()
    stale = [name for name in manifest["shards"] if int(name.split("-")[1]) >= n_shards]
    if stale:  # the input shrank since the last run
        for name in stale:
            for file in manifest["shards"].pop(name)["files"]:
                (out / file).unlink(missing_ok=True)
        text = json.dumps(manifest, indent=1, sort_keys=True)
        _atomic_write(out / MANIFEST, text.encode())
    left_out = tuple(d for entry in manifest["shards"].values() for d in entry.get("skipped", {}))
    return WriteSummary(written, skipped, records, left_out)


def pending_shards(
    episodes: Sequence[DemoEpisode],
    demos_per_shard: int,
    out: Path,
    manifest: dict[str, Any],
    resumed: Callable[[Sequence[DemoEpisode]], None],
) -> Iterator[tuple[str, Sequence[DemoEpisode], list[str]]]:
    """``(name, batch, demo ids)`` of each shard still to write; ``resumed(batch)`` is called for
    each shard the manifest lists complete (same demos, files of the same size and hash)."""
    for s in range((len(episodes) + demos_per_shard - 1) // demos_per_shard):
        batch = episodes[s * demos_per_shard : (s + 1) * demos_per_shard]
        name = f"shard-{s:05d}"
        demos = _demo_ids(batch)
        entry = manifest["shards"].get(name)
        if entry is not None and _shard_complete(out, entry, demos):
            resumed(batch)
            continue
        yield name, batch, demos


def _demo_ids(batch: Sequence[DemoEpisode]) -> list[str]:
    """The ids of a batch; a lazy sequence (``demo_ids``, e.g. a source's) tells them unloaded."""
    ids = getattr(batch, "demo_ids", None)
    return list(ids) if ids is not None else [ep.demo_id for ep in batch]


def _jsonl(lines: list[str]) -> bytes:
    return ("\n".join(lines) + "\n").encode("utf-8") if lines else b""


@dataclass(frozen=True, slots=True)
class Record:
    """One training example read back.

    Attributes:
        image: the ``(H, W, 3)`` uint8 frame, or ``None`` when no images were recorded.
        text: the target answer text.
        plan: the structured labels.
        instruction: the instruction the model reads.
        demo: demonstration id.
        frame: source frame index.
        kind: ``"forward"`` or ``"rewind"``.
        step: index in its sequence.
        action_valid: real rows of the action chunk.
        actions: the ``(K, 7)`` float64 action chunk (padded past the episode end).
        meta: the episode's extras.
        wrist_image: the ``(H, W, 3)`` uint8 wrist frame, or ``None`` when none was stored.
        gripper_width: the finger distance at the frame in metres, or ``None`` (none recorded, or
            records written before the field existed).
    """

    image: NDArray[np.uint8] | None
    text: str
    plan: Plan
    instruction: str
    demo: str
    frame: int
    kind: str
    step: int
    action_valid: int
    actions: NDArray[np.float64]
    meta: dict[str, Any]
    wrist_image: NDArray[np.uint8] | None = None
    gripper_width: float | None = None


class RecordDataset:
    """Random access to the records of an output folder (only shards the manifest lists).

    All JSONL lines are read at construction; images (and wrist images) are memory-mapped, so a
    shuffled ``__getitem__`` reads only the frames it returns.

    Example:
        >>> ds = RecordDataset("out/")  # doctest: +SKIP
        >>> rec = ds[0]; rec.image.shape, rec.text[:26]  # doctest: +SKIP
        ((128, 128, 3), 'The number of subtasks is')
    """

    def __init__(self, out_dir: str | os.PathLike[str]) -> None:
        self.root = Path(out_dir)
        manifest = read_manifest(self.root)
        if manifest is None:
            raise CurationError(f"{self.root}: no {MANIFEST}; not a records folder")
        self.settings: dict[str, Any] = manifest["settings"]
        self._shards = sorted(manifest["shards"])
        self._rows: list[tuple[int, dict[str, Any]]] = []
        for s, name in enumerate(self._shards):
            path = self.root / f"{name}.jsonl"
            with open(path, encoding="utf-8") as fh:
                for number, line in enumerate(fh, 1):
                    try:
                        self._rows.append((s, json.loads(line)))
                    except json.JSONDecodeError as err:
                        raise CurationError(f"{path}:{number}: not valid JSON ({err.msg})") from None
        self._arrays: dict[tuple[int, str], NDArray[np.uint8] | None] = {}

    def __len__(self) -> int:
        return len(self._rows)

    def _frames(self, shard: int, suffix: str) -> NDArray[np.uint8] | None:
        key = (shard, suffix)
        if key not in self._arrays:  # memory-mapped: random access reads one frame
            path = self.root / f"{self._shards[shard]}.{suffix}.npy"
            self._arrays[key] = np.load(path, mmap_mode="r") if path.exists() else None
        return self._arrays[key]

    def __getitem__(self, index: int) -> Record:
        if not -len(self) <= index < len(self):
            raise IndexError(f"record index must be in [0, {len(self)}), actual value: {index}")
        shard, row = self._rows[index]
        images = self._frames(shard, "images")
        wrists = self._frames(shard, "wrist")
        return Record(
            image=None if images is None else np.array(images[row["row"]]),
            text=row["text"],
            plan=Plan.from_dict(row["plan"]),
            instruction=row["instruction"],
            demo=row["demo"],
            frame=row["frame"],
            kind=row["kind"],
            step=row["step"],
            action_valid=row["action_valid"],
            actions=np.asarray(row["actions"], dtype=np.float64),
            meta=row["meta"],
            wrist_image=None if wrists is None else np.array(wrists[row["row"]]),
            gripper_width=row.get("gripper_width"),
        )


def iter_records(out_dir: str | os.PathLike[str]) -> Iterator[Record]:
    """Every record of an output folder, in shard and row order."""
    dataset = RecordDataset(out_dir)
    for i in range(len(dataset)):
        yield dataset[i]
