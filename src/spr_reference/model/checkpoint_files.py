"""Where a task's checkpoint lives in a folder (no torch needed: the evaluation imports this).

``<task>[-<variant>].safetensors`` with ``/`` in a task name turned into ``_`` (``full`` has no
suffix): ``lift.safetensors``, ``lift-baseline.safetensors``, ``libero_object_3-no_rewind.safetensors``.
A task of a suite falls back on the suite's multi-task model (``libero_object.safetensors``).

Example:
    >>> checkpoint_filename("libero_object/3", "no_rewind")
    'libero_object_3-no_rewind.safetensors'
"""

from __future__ import annotations

import copy
import hashlib
import json
import os
import struct
from pathlib import Path
from typing import Any

__all__ = ["checkpoint_filename", "checkpoint_model_config", "file_sha256", "find_checkpoint"]

_MAX_HEADER = 16 * 1024 * 1024
_HASHES: dict[tuple[str, int, int], str] = {}
_CONFIGS: dict[tuple[str, int, int], dict[str, Any]] = {}


def checkpoint_filename(task: str, variant: str = "full") -> str:
    """The file name of ``task``'s checkpoint of ``variant`` (``full``, ``baseline``, ``no_rewind``...)."""
    variant = variant.replace("-", "_")
    suffix = "" if variant == "full" else f"-{variant}"
    return f"{task.replace('/', '_')}{suffix}.safetensors"


def find_checkpoint(folder: str | Path, task: str, variant: str = "full") -> Path:
    """The task's own checkpoint in ``folder`` if it exists, else its suite's; the task's path
    (which does not exist) when neither does."""
    folder = Path(folder)
    own = folder / checkpoint_filename(task, variant)
    if "/" in task and not own.is_file():
        suite = folder / checkpoint_filename(task.split("/", 1)[0], variant)
        if suite.is_file():
            return suite
    return own


def checkpoint_model_config(path: str | Path) -> dict[str, Any]:
    """The model config stored in a checkpoint's metadata, read from the safetensors header alone
    (no torch, no weights): e.g. whether the model needs the wrist camera. Read once per path, size
    and modification time; each call returns its own copy.

    Raises:
        ValueError: naming the file, when it is not a readable safetensors file with a config.
    """
    path = Path(path)
    try:
        key = _file_key(path)
        if key not in _CONFIGS:
            _CONFIGS[key] = _read_model_config(path)
    except OSError as err:
        raise ValueError(f"{str(path)!r} is not a checkpoint with a model config: {err}") from None
    return copy.deepcopy(_CONFIGS[key])


def _read_model_config(path: Path) -> dict[str, Any]:
    try:
        with path.open("rb") as f:
            (size,) = struct.unpack("<Q", f.read(8))
            if not 0 < size <= _MAX_HEADER:
                raise ValueError(f"header size {size} out of range")
            header = json.loads(f.read(size))
        config = json.loads(header["__metadata__"]["config"])
    except (OSError, ValueError, KeyError, TypeError, struct.error) as err:
        raise ValueError(f"{str(path)!r} is not a checkpoint with a model config: {err}") from None
    if not isinstance(config, dict):
        raise ValueError(f"{str(path)!r}: the stored model config is not an object")
    return config


def _file_key(path: str | Path) -> tuple[str, int, int]:
    """What a cached read of ``path`` is valid for: its name, size and modification time."""
    st = os.stat(path)
    return str(path), st.st_size, st.st_mtime_ns


def file_sha256(path: str | Path) -> str:
    """The sha256 of a file (cached per path, size and modification time)."""
    key = _file_key(path)
    if key not in _HASHES:
        digest = hashlib.sha256()
        with open(path, "rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                digest.update(block)
        _HASHES[key] = digest.hexdigest()
    return _HASHES[key]
