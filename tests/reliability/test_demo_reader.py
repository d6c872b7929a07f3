"""Item 9 of issue 15: the demo reader bounds its work and names file, record and field."""

from __future__ import annotations

import random
import re
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

h5py = pytest.importorskip("h5py")

from spr_reference.demos.hdf5_checks import memory_bound  # noqa: E402
from spr_reference.demos.recording import DemoFileError, read_demos  # noqa: E402

from ._files import write_demo_file  # noqa: E402


@pytest.fixture
def demos(tmp_path: Path) -> Path:
    return write_demo_file(tmp_path / "demos.hdf5", images=8)


def _edit(path: Path, change: Callable[[Any], None]) -> Path:
    with h5py.File(path, "r+") as f:
        change(f)
    return path


def _replace(f: Any, key: str, value: Any) -> None:
    del f[key]
    f[key] = value


def _attr(where: str, key: str, value: Any) -> Callable[[Any], None]:
    return lambda f: f[where].attrs.__setitem__(key, value)


def _dataset(key: str, value: Any) -> Callable[[Any], None]:
    return lambda f: _replace(f, key, value)


def _huge_states(f: Any) -> None:
    del f["data/demo_0/states"]
    f.create_dataset(
        "data/demo_0/states", shape=(25, 2_000_000), dtype="f8", chunks=(1, 4096), compression="gzip"
    )


def _group_for_actions(f: Any) -> None:
    del f["data/demo_0/actions"]
    f.create_group("data/demo_0/actions")


D0, D1 = "/data/demo_0", "/data/demo_1"
EDITS: dict[str, tuple[Callable[[Any], None], str, str]] = {
    "success is a string": (
        _attr(D1, "success", "no"),
        D1,
        "attribute 'success' must be a bool, actual value: 'no'",
    ),
    "num_samples is text": (
        _attr(D0, "num_samples", "abc"),
        D0,
        "attribute 'num_samples' must be an integer, actual value: 'abc'",
    ),
    "num_samples is huge": (
        _attr(D0, "num_samples", 10**12),
        D0,
        "attribute 'num_samples' must be in [0, 1000000], actual value: 10",
    ),
    "instruction is a number": (
        _attr(D0, "instruction", 3),
        D0,
        "attribute 'instruction' must be a string, actual value: 3",
    ),
    "init_state is a float": (
        _attr(D0, "init_state", float("nan")),
        D0,
        "attribute 'init_state' must be an integer, actual value: nan",
    ),
    "states are NaN": (
        _dataset(f"{D0}/states", np.full((25, 10), np.nan)),
        f"{D0}/states",
        "contains NaN or infinite values",
    ),
    "obs are infinite": (
        _dataset(f"{D0}/obs/eef_pos", np.full((25, 3), np.inf)),
        f"{D0}/obs/eef_pos",
        "contains NaN or infinite",
    ),
    "actions are a group": (_group_for_actions, D0, "'actions' must be a dataset"),
    "actions are text": (
        _dataset(f"{D0}/actions", np.full((25, 7), b"x")),
        f"{D0}/actions",
        "must be of dtype kind f, actual dtype: |S1",
    ),
    "obs is missing": (lambda f: f.__delitem__(f"{D1}/obs"), D1, "missing 'obs'"),
    "dones are not flags": (
        _dataset(f"{D0}/dones", np.full(25, 7, np.uint8)),
        f"{D0}/dones",
        "must hold only 0 and 1",
    ),
    "grip pixels off the grid": (
        _dataset(f"{D0}/obs/grip_pixel", np.full((25, 2), 300, np.int16)),
        f"{D0}/obs/grip_pixel",
        "must hold values in [-1, 255]",
    ),
    "a huge claimed shape": (_huge_states, f"{D0}/states", "has an implausible shape (25, 2000000)"),
    "env_args not JSON": (_attr("data", "env_args", "{oops"), "/data", "env_args is not valid JSON"),
    "env_args too deep": (_attr("data", "env_args", "[" * 100_000), "/data", "env_args is not valid JSON"),
    "env_args a list": (_attr("data", "env_args", "[1]"), "/data", "env_args must be a JSON object"),
    "format_version text": (
        _attr("data", "format_version", "1"),
        "/data",
        "attribute 'format_version' must be an integer",
    ),
    "a stray member": (
        lambda f: f["data"].create_group("notes"),
        "/data/notes",
        "unexpected member (only demo_<i> groups are allowed)",
    ),
}


@pytest.mark.parametrize("name", EDITS)
def test_item9_bad_content_is_a_named_error(demos: Path, name: str) -> None:
    change, where, detail = EDITS[name]
    _edit(demos, change)
    with pytest.raises(DemoFileError, match="^" + re.escape(f"{demos}: {where}: {detail}")):
        read_demos(demos)


HEADER_PATCHES = [(8, b"\x07"), (13, b"\x04"), (16, b"\x00\x00"), (20, b"\x01"), (24, b"\x10"),
                  (40, b"\xff\xff\xff"), (40, b"\x00\x00\x00"), (64, b"\xff\xff\xff")]  # fmt: skip


@pytest.mark.parametrize(("offset", "data"), HEADER_PATCHES)
def test_item9_a_corrupt_header_is_refused_before_h5py_opens_the_file(
    demos: Path, monkeypatch: pytest.MonkeyPatch, offset: int, data: bytes
) -> None:
    raw = bytearray(demos.read_bytes())
    raw[offset : offset + len(data)] = data
    demos.write_bytes(bytes(raw))

    def never(*args: object, **kwargs: object) -> None:
        raise AssertionError("h5py opened a file with a corrupt superblock")

    monkeypatch.setattr(h5py, "File", never)
    with pytest.raises(DemoFileError, match="^" + re.escape(f"{demos}: not a readable HDF5 file (")):
        read_demos(demos)


@pytest.mark.parametrize("keep", [0, 7, 95, 500, 5000, -1])
def test_item9_a_truncated_file_is_refused_unread(demos: Path, keep: int) -> None:
    raw = demos.read_bytes()
    demos.write_bytes(raw[:keep])
    with pytest.raises(DemoFileError, match="^" + re.escape(f"{demos}: not a readable HDF5 file")):
        read_demos(demos)


def test_item9_random_corruptions_give_a_demo_file_error_or_a_valid_file(demos: Path) -> None:
    good = demos.read_bytes()
    rng = random.Random(0)
    outcomes = {"refused": 0, "read": 0}
    messages: list[tuple[str, str]] = []
    for _ in range(60):
        raw = bytearray(good)
        at = rng.randrange(len(raw) - 3)
        raw[at : at + 3] = bytes(rng.randrange(256) for _ in range(3))
        demos.write_bytes(bytes(raw))
        try:
            read_demos(demos)
        except DemoFileError as err:  # the file itself (where "") or an HDF5 path
            messages.append((err.where, str(err)))
            outcomes["refused"] += 1
        else:
            outcomes["read"] += 1  # the bytes hit image pixels or padding
    assert outcomes["refused"] > 0 and sum(outcomes.values()) == 60
    assert all(w in ("", "/") or w.startswith("/data") for w, _ in messages), messages
    assert all(m.startswith(f"{demos}: ") for _, m in messages), messages


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="RLIMIT_AS bound on Linux only")
def test_item9_attribute_reads_run_under_a_memory_bound() -> None:
    # A corrupt variable-length string reference made HDF5 allocate 4 GiB before failing.
    import resource

    before = resource.getrlimit(resource.RLIMIT_AS)
    with pytest.raises(MemoryError), memory_bound(64 << 20):
        bytearray(1 << 30)
    assert resource.getrlimit(resource.RLIMIT_AS) == before
    assert len(bytearray(1 << 28)) == 1 << 28  # and nothing is bounded afterwards
