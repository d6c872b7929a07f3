"""Atomic file writes: a temporary file beside the target, flushed to disk, then renamed over it.

A reader (or a rerun after ``kill -9``) sees the old file or the new one, never half of one.
Temporary files are named ``.<name>.<pid>.tmp`` (``.<name>.<pid>.tmp<suffix>`` for writers that
choose the format from the suffix), so :func:`remove_stale_temps` can find the ones a killed
process left behind and remove them, sparing those of processes still running.

Both packages write through this module: the logs, reports and configs of the core, and the
records, demos, checkpoints, reports and figures of ``spr_reference``.

Example:
    >>> import tempfile, pathlib
    >>> folder = pathlib.Path(tempfile.mkdtemp())
    >>> atomic_write(folder / "report.json", '{"ok": true}\\n')
    >>> (folder / "report.json").read_text()
    '{"ok": true}\\n'
    >>> with atomic_path(folder / "plot.png", keep_suffix=True) as tmp:
    ...     _ = tmp.write_bytes(b"png")  # any writer that takes a path
    >>> tmp.name.endswith(".tmp.png"), tmp.exists(), sorted(p.name for p in folder.iterdir())
    (True, False, ['plot.png', 'report.json'])
"""

from __future__ import annotations

import contextlib
import os
import re
from collections.abc import Iterator
from pathlib import Path
from typing import Final

__all__ = ["atomic_path", "atomic_write", "remove_stale_temps", "temp_path"]

_TEMP: Final = re.compile(r"\.(?P<name>.+)\.(?P<pid>\d{1,10})\.tmp(?:\.[^.]+)?")


def temp_path(path: str | os.PathLike[str], *, keep_suffix: bool = False) -> Path:
    """The temporary file this process writes ``path`` through (in the same folder).

    Example:
        >>> temp_path("out/results.md").name == f".results.md.{os.getpid()}.tmp"
        True
    """
    target = Path(path)
    suffix = target.suffix if keep_suffix else ""
    return target.with_name(f".{target.name}.{os.getpid()}.tmp{suffix}")


def _fsync(path: Path) -> None:
    with open(path, "rb+") as fh:
        os.fsync(fh.fileno())


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str], *, keep_suffix: bool = False) -> Iterator[Path]:
    """A temporary path to write; when the block ends without error it replaces ``path``.

    On an exception the temporary file is removed and ``path`` is left as it was. The folder of
    ``path`` must exist.

    Args:
        path: the file to (over)write.
        keep_suffix: end the temporary name with ``path``'s suffix (for writers such as
            ``imageio`` that pick the format from it).
    """
    target = Path(path)
    tmp = temp_path(target, keep_suffix=keep_suffix)
    try:
        yield tmp
        _fsync(tmp)
        os.replace(tmp, target)
    finally:
        tmp.unlink(missing_ok=True)


def atomic_write(path: str | os.PathLike[str], data: str | bytes, *, encoding: str = "utf-8") -> None:
    """Write ``data`` (text or bytes) to ``path`` atomically."""
    payload = data.encode(encoding) if isinstance(data, str) else data
    with atomic_path(path) as tmp:
        tmp.write_bytes(payload)


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OSError, OverflowError):
        return True  # someone else's process, or cannot tell: leave its file alone
    return True


def remove_stale_temps(folder: str | os.PathLike[str], *, recursive: bool = False) -> list[Path]:
    """Remove the temporary files (see the module docstring) that dead processes left in ``folder``.

    Args:
        folder: where to look (nothing happens if it does not exist).
        recursive: also look in every subfolder.

    Returns:
        The files removed.

    Example:
        >>> import tempfile, pathlib
        >>> folder = pathlib.Path(tempfile.mkdtemp())
        >>> _ = (folder / ".shard-00000.jsonl.999999999.tmp").write_text("torn")
        >>> [p.name for p in remove_stale_temps(folder)]
        ['.shard-00000.jsonl.999999999.tmp']
    """
    root = Path(folder)
    if not root.is_dir():
        return []
    candidates = root.rglob(".*.tmp*") if recursive else root.glob(".*.tmp*")
    removed = []
    for path in sorted(candidates):
        match = _TEMP.fullmatch(path.name)
        if match is None or not path.is_file() or _alive(int(match.group("pid"))):
            continue
        path.unlink(missing_ok=True)
        removed.append(path)
    return removed
