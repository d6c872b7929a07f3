"""Bounded, typed reading of HDF5 files for the demo reader: every failure is a ``DemoFileError``.

A corrupt file must give a clear error naming the file, the HDF5 path and the problem, never a
traceback, a silent wrong value or unbounded work. So, before h5py touches a file, its
superblock is checked (signature, version, field sizes, and an end-of-file address equal to the
file size: a truncated or patched file is refused unread); then every dataset's shape and dtype are
checked against what the layout allows *before* it is read (a corrupt dimension never makes
h5py fill gigabytes), attributes are read with their types checked (``success="no"`` is an
error, not ``True``), and every exception h5py raises becomes a ``DemoFileError`` at the path
being read. Attribute values are read under a memory bound (Linux: ``RLIMIT_AS`` raised by
:data:`ATTRIBUTE_MEMORY` over what the process maps, for the read only): a corrupt
variable-length string reference made HDF5 allocate 4 GiB before it failed.
"""

from __future__ import annotations

import os
import struct
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any, Final, NoReturn

import numpy as np
from numpy.typing import NDArray

__all__ = ["H5_READ_ERRORS", "HDF5Reader", "check_superblock", "memory_bound"]

_SIGNATURE: Final = b"\x89HDF\r\n\x1a\n"
H5_READ_ERRORS: Final = (
    OSError,
    RuntimeError,
    KeyError,
    TypeError,
    ValueError,
    AttributeError,
    IndexError,
    RecursionError,
    OverflowError,
    MemoryError,
    UnicodeDecodeError,
)
"""What h5py raises on corrupt files (one of each was seen on corrupted demo files)."""
MAX_DIM: Final = 1_000_000
"""Largest dimension of a dataset (steps, state width, image side) accepted."""
MAX_BYTES: Final = 4 << 30
"""Largest dataset read (4 GiB); a corrupt shape claiming more is refused before any read."""
ATTRIBUTE_MEMORY: Final = 256 << 20
"""Memory an attribute read may allocate (256 MiB; ours are a few KiB)."""


@contextmanager
def memory_bound(extra: int) -> Iterator[None]:
    """Let this process map at most ``extra`` more bytes inside the block (Linux; elsewhere a no-op).

    An allocation past the bound fails (the library reports an error) instead of taking memory.
    """
    try:
        import resource

        with open("/proc/self/statm", encoding="ascii") as fh:
            mapped = int(fh.read().split()[0]) * os.sysconf("SC_PAGE_SIZE")
        soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    except (ImportError, OSError, ValueError, AttributeError):
        yield
        return
    limit = mapped + extra
    unlimited = resource.RLIM_INFINITY
    if (soft != unlimited and soft <= limit) or (hard != unlimited and hard < limit):
        yield  # already bounded at least as tightly
        return
    resource.setrlimit(resource.RLIMIT_AS, (limit, hard))
    try:
        yield
    finally:
        resource.setrlimit(resource.RLIMIT_AS, (soft, hard))


Fail = Callable[[str, str], NoReturn]


def check_superblock(path: str | os.PathLike[str], fail: Fail) -> None:
    """Refuse a file whose HDF5 superblock is missing, corrupt or disagrees with the file size."""
    size = os.path.getsize(path)
    with open(path, "rb") as fh:
        head = fh.read(96)
    if len(head) < 96 or not head.startswith(_SIGNATURE):
        fail("", "not a readable HDF5 file (no HDF5 signature at the start)")
    version = head[8]
    if version in (0, 1):
        offsets, lengths = head[13], head[14]
        leaf_k, internal_k, flags = struct.unpack_from("<HHI", head, 16)
        shift = 4 * version  # v1 adds the indexed-storage K and 2 reserved bytes before the base address
        base_at, eof_at, root_at = 24 + shift, 40 + shift, 64 + shift
        sizes_ok = head[9] == 0 and head[10] == 0 and head[12] == 0 and leaf_k and internal_k and not flags
    elif version in (2, 3):
        offsets, lengths = head[9], head[10]
        base_at, eof_at, root_at = 12, 28, 36
        sizes_ok = True
    else:
        fail("", f"not a readable HDF5 file (unknown superblock version {version})")
    if offsets != 8 or lengths != 8 or not sizes_ok:
        fail("", "not a readable HDF5 file (corrupt superblock)")
    base, eof = struct.unpack_from("<Q", head, base_at)[0], struct.unpack_from("<Q", head, eof_at)[0]
    root = struct.unpack_from("<Q", head, root_at)[0]
    if base != 0 or not 0 < root < size:
        fail("", "not a readable HDF5 file (corrupt superblock)")
    if eof != size:
        fail(
            "",
            f"not a readable HDF5 file (truncated or corrupt: the superblock gives {eof} bytes, "
            f"the file has {size})",
        )


class HDF5Reader:
    """Reads one open file, remembering where it is so any failure names the HDF5 path.

    Args:
        fail: raises the caller's error (``error``) for ``(where, detail)``.
        h5py: the h5py module.
        error: the caller's error class, let through untouched.
    """

    def __init__(self, fail: Fail, h5py: Any, error: type[Exception]) -> None:
        self.fail = fail
        self.where = "/"
        self._h5py = h5py
        self._error = error

    @contextmanager
    def at(self, where: str) -> Iterator[None]:
        """Report failures inside the block at ``where``; translate every h5py exception."""
        outer, self.where = self.where, where
        try:
            yield
        except self._error:
            raise
        except H5_READ_ERRORS as err:
            self.fail(self.where, f"unreadable ({type(err).__name__}: {str(err)[:200]})")
        self.where = outer

    def check(self, cond: bool, detail: str, where: str | None = None) -> None:
        """Fail with ``detail`` at ``where`` (default: the current path) unless ``cond``."""
        if not cond:
            self.fail(self.where if where is None else where, detail)

    def member(self, group: Any, key: str, kind: str) -> Any:
        """``group[key]``, which must exist and be a ``"group"`` or a ``"dataset"``."""
        self.check(key in group, f"missing {key!r}")
        value = group[key]
        cls = self._h5py.Group if kind == "group" else self._h5py.Dataset
        self.check(isinstance(value, cls), f"{key!r} must be a {kind}")
        return value

    def array(
        self, group: Any, key: str, shape: tuple[int | None, ...], kinds: str, where: str
    ) -> NDArray[Any]:
        """A dataset read whole, after its shape and dtype kind (``numpy.dtype.kind`` letters) were
        checked against the file's metadata. ``shape[0]`` is the number of rows (steps); a
        ``None`` elsewhere allows any size (bounded by :meth:`read`)."""
        dataset = self.member(group, key, "dataset")
        actual = tuple(int(d) for d in dataset.shape)
        rows, *rest = shape
        want = "(N" + "".join(f", {'M' if d is None else d}" for d in rest) + ("," if not rest else "") + ")"
        fits = len(actual) == len(shape) and all(
            w is None or a == w for a, w in zip(actual[1:], rest, strict=True)
        )
        self.check(fits, f"must have shape {want}, actual shape: {actual}", where)
        self.check(actual[0] == rows, f"has {actual[0]} rows but num_samples is {rows}", where)
        self.check(
            dataset.dtype.kind in kinds,
            f"must be of dtype kind {'/'.join(kinds)}, actual dtype: {dataset.dtype}",
            where,
        )
        return self.read(dataset, where)

    def read(self, dataset: Any, where: str) -> NDArray[Any]:
        """A dataset read whole, unless its shape is implausible (a corrupt dimension)."""
        actual = tuple(int(d) for d in dataset.shape)
        size = int(np.prod(actual, dtype=np.float64) * dataset.dtype.itemsize)
        self.check(
            all(a <= MAX_DIM for a in actual) and size <= MAX_BYTES,
            f"has an implausible shape {actual} ({size} bytes; corrupt?)",
            where,
        )
        return np.asarray(dataset[()])

    def attr(self, attrs: Any, key: str, kind: type, where: str, *, default: Any = ...) -> Any:
        """Attribute ``key`` as ``int``, ``bool`` or ``str``, its stored type checked."""
        if key not in attrs:
            self.check(default is not ..., f"missing attribute {key!r}", where)
            return default
        with memory_bound(ATTRIBUTE_MEMORY):
            value = attrs[key]
        shown = value.item() if isinstance(value, np.generic) else value  # 3, not np.int64(3)
        if kind is bool:
            ok = isinstance(value, (bool, np.bool_)) or (_is_int(value) and int(value) in (0, 1))
            self.check(ok, f"attribute {key!r} must be a bool, actual value: {shown!r:.60}", where)
            return bool(value)
        if kind is int:
            self.check(
                _is_int(value), f"attribute {key!r} must be an integer, actual value: {shown!r:.60}", where
            )
            return int(value)
        if isinstance(value, (bytes, np.bytes_)):
            try:
                value = bytes(value).decode("utf-8")
            except UnicodeDecodeError:
                self.fail(where, f"attribute {key!r} is not valid UTF-8")
        self.check(
            isinstance(value, str), f"attribute {key!r} must be a string, actual value: {shown!r:.60}", where
        )
        return str(value)


def _is_int(value: Any) -> bool:
    return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))
