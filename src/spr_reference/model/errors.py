"""Errors of the reference model: one base class, so callers can catch the whole subsystem."""

from __future__ import annotations

from pathlib import Path

__all__ = ["CheckpointError", "ModelError", "TokenizerError"]


class ModelError(Exception):
    """Base class of every error raised by :mod:`spr_reference.model`."""


class TokenizerError(ModelError, ValueError):
    """A text or token sequence is not in the SPR answer language the tokenizer writes."""


class CheckpointError(ModelError):
    """A checkpoint is missing, truncated, corrupt or from an incompatible version.

    Attributes:
        path: the file that could not be read.
        detail: what was wrong, in words.
    """

    def __init__(self, path: str | Path, detail: str) -> None:
        self.path = Path(path)
        self.detail = detail
        super().__init__(f"cannot load checkpoint {str(self.path)!r}: {detail}")
