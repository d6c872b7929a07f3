"""Where a task's checkpoint lives in a folder (no torch needed: the evaluation imports this).

``<task>[-<variant>].safetensors`` with ``/`` in a task name turned into ``_`` (``full`` has no
suffix): ``lift.safetensors``, ``lift-baseline.safetensors``, ``libero_object_3-no_rewind.safetensors``.
A task of a suite falls back on the suite's multi-task model (``libero_object.safetensors``).

Example:
    >>> checkpoint_filename("libero_object/3", "no_rewind")
    'libero_object_3-no_rewind.safetensors'
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["checkpoint_filename", "find_checkpoint"]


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
