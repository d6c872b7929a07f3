"""The file half of ``benchmarks/fuzz.py``: corrupted demo files and checkpoints.

Each file is read in a worker process (``spawn``) under a time limit, so a hang is counted (the
worker is killed and replaced) instead of stopping the run; the worker's peak memory is reported
(a crafted checkpoint must not allocate gigabytes). A demo file must read, or raise
``DemoFileError`` naming the file (and the HDF5 path, when inside it); a checkpoint must load
with finite weights, or raise ``CheckpointError``.
"""

from __future__ import annotations

import json
import multiprocessing
import random
import resource
import shutil
import struct
import tempfile
from collections import Counter
from pathlib import Path
from typing import Any

LIMIT_S = 120.0
"""A read taking longer than this counts as a hang."""
LIMIT_MIB = 1024.0
"""A worker whose peak memory passes this (1 GiB) counts as a failure: some file made it allocate."""


def _peak_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def read_demo_file(path: str) -> tuple[str, float]:
    """How reading ``path`` ended (``read``, ``refused`` or ``FAIL ...``), and this worker's peak
    memory in MiB."""
    from spr_reference.demos.recording import DemoFileError, read_demos

    try:
        read_demos(path)
    except DemoFileError as err:
        named = str(err).startswith(f"{path}: ") and (err.where == "" or err.where.startswith("/"))
        outcome = "refused" if named else f"FAIL the error names no file or HDF5 path: {err}"
    except Exception as err:
        outcome = f"FAIL {type(err).__name__}: {err}"
    else:
        outcome = "read"
    return outcome, _peak_mib()


def load_checkpoint_file(path: str) -> tuple[str, float]:
    """How loading ``path`` ended, and this worker's peak memory in MiB."""
    import torch

    from spr_reference.model.checkpoint import load_checkpoint
    from spr_reference.model.errors import CheckpointError

    try:
        ckpt = load_checkpoint(path)
    except CheckpointError:
        outcome = "refused"
    except Exception as err:
        outcome = f"FAIL {type(err).__name__}: {err}"
    else:
        finite = all(bool(torch.isfinite(p).all()) for p in ckpt.net.parameters())
        outcome = "loaded" if finite else "FAIL loaded non-finite weights"
    return outcome, _peak_mib()


class _Runner:
    """One worker process at a time; replaced after a hang."""

    def __init__(self) -> None:
        self._context = multiprocessing.get_context("spawn")
        self._pool = self._context.Pool(1)

    def run(self, fn: Any, path: str) -> Any:
        try:
            return self._pool.apply_async(fn, (path,)).get(LIMIT_S)
        except multiprocessing.TimeoutError:
            self._pool.terminate()
            self._pool = self._context.Pool(1)
            return None

    def close(self) -> None:
        self._pool.terminate()


def _good_demo_file(path: Path) -> None:
    import numpy as np

    from spr_reference.demos.recording import DemoWriter

    rng = np.random.default_rng(0)
    settings = {"task": {"family": "robosuite", "env_class": "Lift", "name": "lift"}}
    with DemoWriter(path, task="lift", instruction="lift the red cube", env_args=settings) as writer:
        for i in range(2):
            n = 30
            obs = {"eef_pos": rng.normal(size=(n, 3)), "eef_quat": rng.normal(size=(n, 4)),
                   "gripper_qpos": rng.normal(size=(n, 2)), "joint_pos": rng.normal(size=(n, 7)),
                   "grip_pixel": rng.integers(0, 255, size=(n, 2)).astype(np.int16),
                   "agentview_image": rng.integers(0, 255, size=(n, 16, 16, 3), dtype=np.uint8)}  # fmt: skip
            actions = np.c_[rng.uniform(-1, 1, size=(n, 6)), np.r_[-np.ones(10), np.ones(n - 10)]]
            writer.add(rng.normal(size=(n, 12)), actions, obs, success=True, init_state=i, instruction="lift")


def _edit_demo(path: Path, rng: random.Random) -> None:
    import h5py
    import numpy as np

    demo = f"data/demo_{rng.randrange(2)}"
    with h5py.File(path, "r+") as f:
        kind = rng.randrange(8)
        if kind == 0:
            f[demo].attrs[rng.choice(["success", "num_samples", "init_state", "instruction"])] = rng.choice(
                ["no", 3.5, -(10**12), b"\xff", np.zeros(3)]
            )
        elif kind == 1:
            key = rng.choice(["states", "actions", "obs/eef_pos"])
            shape = f[f"{demo}/{key}"].shape
            del f[f"{demo}/{key}"]
            f[f"{demo}/{key}"] = np.full(shape, rng.choice([np.nan, np.inf]))
        elif kind == 2:
            del f[f"{demo}/{rng.choice(['states', 'actions', 'dones', 'obs', 'obs/grip_pixel'])}"]
        elif kind == 3:
            del f[f"{demo}/states"]
            f.create_dataset(f"{demo}/states", shape=(30, rng.choice([2_000_000, 10**9])), dtype="f8",
                             chunks=(1, 1024), compression="gzip")  # fmt: skip
        elif kind == 4:
            del f[f"{demo}/actions"]
            f.create_group(f"{demo}/actions")
        elif kind == 5:
            f["data"].attrs[rng.choice(["env_args", "format_version", "total", "format"])] = rng.choice(
                ["[" * 50_000, "{bad", 7, "spr-demos", np.int64(2)]
            )
        elif kind == 6:
            f["data"].create_group(rng.choice(["demo_x", "notes", "demo_99999999999999999999"]))
        else:
            del f[f"{demo}/obs/agentview_image"]
            f[f"{demo}/obs/agentview_image"] = np.zeros((30, 16, 16), np.float32)


def fuzz_demo_files(n: int, rng: random.Random, runner: _Runner, tmp: Path) -> dict[str, Any]:
    good = tmp / "good.hdf5"
    _good_demo_file(good)
    raw = good.read_bytes()
    outcome: Counter[str] = Counter()
    failures: list[str] = []
    peak = 0.0
    for i in range(n):
        path = tmp / f"demo{i}.hdf5"
        kind = rng.random()
        if kind < 0.7:
            data = bytearray(raw)
            at = rng.randrange(4096) if kind < 0.4 else rng.randrange(len(raw) - 3)
            data[at : at + 3] = bytes(rng.randrange(256) for _ in range(3))
            path.write_bytes(bytes(data))
        elif kind < 0.8:
            path.write_bytes(raw[: rng.randrange(len(raw))])
        else:
            shutil.copy(good, path)
            _edit_demo(path, rng)
        result = runner.run(read_demo_file, str(path))
        label = "HANG" if result is None else result[0]
        peak = max(peak, 0.0 if result is None else result[1])
        outcome[label.split(" ", 1)[0] if label.startswith("FAIL") else label] += 1
        if label in ("HANG",) or label.startswith("FAIL"):
            failures.append(f"demo file {i}: {label}")
        path.unlink()
    if peak > LIMIT_MIB:
        failures.append(f"the worker's peak memory reached {peak:.0f} MiB (limit {LIMIT_MIB:.0f})")
    return {"tried": n, "outcomes": dict(outcome), "failures": failures, "peak_worker_rss_mib": peak}


def _rewrite_header(raw: bytes, change: Any) -> bytes:
    size = struct.unpack("<Q", raw[:8])[0]
    header = json.loads(raw[8 : 8 + size])
    change(header)
    text = json.dumps(header).encode()
    return struct.pack("<Q", len(text)) + text + raw[8 + size :]


def _crafted(rng: random.Random) -> Any:
    def config_change(header: dict[str, Any]) -> None:
        config = json.loads(header["__metadata__"]["config"])
        key, value = rng.choice([("d_model", 1024), ("d_model", 4096), ("d_model", 10**6), ("layers", 12),
                                 ("max_answer_tokens", 1024), ("channels", [4096] * 4), ("heads", 3),
                                 ("image_size", 10**6), ("mlp_ratio", 8), ("grid", 16)])  # fmt: skip
        config[key] = value
        header["__metadata__"]["config"] = json.dumps(config)

    def metadata_junk(header: dict[str, Any]) -> None:
        key = rng.choice(["tokenizer", "action_stats", "info", "format", "version", "config", "sha256"])
        header["__metadata__"][key] = rng.choice(
            ["[]", "{", "null", "[" * 50_000, '{"words": 5}', "2", "0" * 64]
        )

    def tensor_junk(header: dict[str, Any]) -> None:
        name = rng.choice([k for k in header if k != "__metadata__"])
        entry = header[name]
        choice = rng.randrange(3)
        if choice == 0:
            entry["shape"] = [rng.choice([1, 10**9]), 1]
        elif choice == 1:
            entry["dtype"] = rng.choice(["F64", "I64", "BOOL", "X"])
        else:
            entry["data_offsets"] = [0, 10**12]

    return rng.choice([config_change, metadata_junk, tensor_junk])


def fuzz_checkpoints(n: int, rng: random.Random, runner: _Runner, tmp: Path) -> dict[str, Any]:
    from safetensors import safe_open
    from safetensors.torch import save_file

    from spr_reference.model import checkpoint as module

    shipped = Path(module.__file__).parent / "checkpoints" / "lift.safetensors"
    ckpt = module.load_checkpoint(shipped)
    hashed = module.save_checkpoint(
        tmp / "hashed.safetensors", ckpt.net, ckpt.tokenizer, ckpt.stats, half=True
    )
    bases = {"shipped (no hash)": shipped.read_bytes(), "hashed": hashed.read_bytes()}
    outcome: Counter[str] = Counter()
    failures: list[str] = []
    peak = 0.0
    for i in range(n):
        base_name = rng.choice(sorted(bases))
        raw = bases[base_name]
        path = tmp / f"ckpt{i}.safetensors"
        kind = rng.randrange(5)
        if kind == 0:  # flip one bit of the weights
            data = bytearray(raw)
            at = rng.randrange(8 + struct.unpack("<Q", raw[:8])[0], len(raw))
            data[at] ^= 1 << rng.randrange(8)
            path.write_bytes(bytes(data))
        elif kind == 1:
            path.write_bytes(raw[: rng.randrange(len(raw))])
        elif kind == 2:
            path.write_bytes(_rewrite_header(raw, _crafted(rng)))
        elif kind == 3:  # a NaN or inf weight, the file otherwise well formed
            path.write_bytes(raw)
            with safe_open(str(path), framework="pt") as f:
                tensors = {k: f.get_tensor(k) for k in f.keys()}  # noqa: SIM118
                metadata = f.metadata()
            name = rng.choice(sorted(k for k, v in tensors.items() if v.is_floating_point()))
            flat = tensors[name].clone().reshape(-1)
            flat[rng.randrange(flat.numel())] = rng.choice([float("nan"), float("inf")])
            tensors[name] = flat.reshape(tensors[name].shape)
            save_file(tensors, str(path), metadata=metadata)
        else:
            path.write_bytes(bytes(rng.randrange(256) for _ in range(rng.randrange(1, 4096))))
        result = runner.run(load_checkpoint_file, str(path))
        label = "HANG" if result is None else result[0]
        peak = max(peak, 0.0 if result is None else result[1])
        key = label.split(" ", 1)[0] if label.startswith("FAIL") else label
        outcome[f"{key} ({base_name})" if key in ("loaded", "refused") else key] += 1
        if label == "HANG" or label.startswith("FAIL"):
            failures.append(f"checkpoint {i} ({base_name}, kind {kind}): {label}")
        path.unlink()
    if peak > LIMIT_MIB:
        failures.append(f"the worker's peak memory reached {peak:.0f} MiB (limit {LIMIT_MIB:.0f})")
    return {"tried": n, "outcomes": dict(outcome), "failures": failures, "peak_worker_rss_mib": peak}


def fuzz(demos: int, checkpoints: int, seed: int) -> dict[str, Any]:
    """Both corruption runs; a target whose dependencies are missing is left out."""
    import importlib.util

    results: dict[str, Any] = {}
    targets = [
        ("demo files", demos, "h5py", fuzz_demo_files),
        ("checkpoints", checkpoints, "torch", fuzz_checkpoints),
    ]
    with tempfile.TemporaryDirectory() as tmp:
        for offset, (name, n, needs, run) in enumerate(targets):
            if not n or importlib.util.find_spec(needs) is None:
                continue
            runner = _Runner()  # a fresh worker per target: its peak memory is the target's own
            try:
                results[name] = run(n, random.Random(seed + offset), runner, Path(tmp))
            finally:
                runner.close()
    return results
