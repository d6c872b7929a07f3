"""Fingerprint the three computations a closed-loop episode depends on, to compare two hosts.

Run the same command on two machines and compare the printed lines::

    MUJOCO_GL=egl python benchmarks/host_fingerprint.py
    MUJOCO_GL=egl MKL_CBWR=COMPATIBLE python benchmarks/host_fingerprint.py --json out.json

A recorded episode reproduces on another host only if every layer gives the same bits there:

- ``physics``: a LIBERO-Object scene from fixed initial state 40, stepped 60 times with a fixed
  action sequence (MuJoCo): a hash of the final simulator state;
- ``frames``: the policy and wrist images of the first and last of those steps, rendered offscreen
  without multisampling (llvmpipe under EGL on a CPU-only machine, which compiles its rasteriser
  for the host's vector unit): a hash of the pixels;
- ``answers``: the shipped LIBERO-Object model's answers to ``--queries`` fixed pseudo-random
  images (torch on the CPU, MKL's matrix products, the ATen kernels of the host's vector width,
  ``torch.backends.cpu.get_cpu_capability()``), 1 thread: a hash of the token ids, and of the
  count probabilities' exact bits (a change in the last bit shows there first, before it flips
  an id in a near tie).

The first lines name the host: CPU model, torch's CPU capability, ``MKL_CBWR`` and
``ATEN_CPU_CAPABILITY`` (the two environment variables that pin MKL's and ATen's code paths).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import platform
import struct
import types
from pathlib import Path
from typing import Any

import numpy as np

TASK = "libero_object/0"
INSTRUCTION = "pick up the alphabet soup and place it in the basket"


def _digest(*parts: bytes) -> str:
    h = hashlib.sha256()
    for part in parts:
        h.update(part)
    return h.hexdigest()[:16]


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def sim_fingerprint(steps: int) -> dict[str, str]:
    """Hashes of the physics state and of the rendered frames after ``steps`` fixed actions."""
    from spr_reference.sim import EnvConfig, make_env

    env = make_env(TASK, EnvConfig(image_size=128, wrist=True, render_samples=0))
    try:
        obs = env.reset(40)
        frames = [obs.image.tobytes(), obs.wrist_image.tobytes()]
        actions = np.random.default_rng(0).uniform(-0.5, 0.5, size=(steps, 7))
        for action in actions:
            obs = env.step(action)
        obs = env.observe(render=True)
        frames += [obs.image.tobytes(), obs.wrist_image.tobytes()]
        return {"physics": _digest(env.get_state().tobytes()), "frames": _digest(*frames)}
    finally:
        env.close()


def answer_fingerprint(queries: int) -> dict[str, str]:
    """Hashes of the shipped LIBERO-Object model's answers (ids, count probabilities' bits)."""
    import torch

    from spr_reference.model import SPRPolicy

    policy = SPRPolicy.pretrained(TASK, threads=1)
    rng = np.random.default_rng(0)
    ids: list[tuple[int, ...]] = []
    bits: list[bytes] = []
    for _ in range(queries):
        image, wrist = (rng.integers(0, 256, size=(128, 128, 3), dtype=np.uint8) for _ in range(2))
        out = policy(types.SimpleNamespace(image=image, wrist_image=wrist), INSTRUCTION)
        ids.append(out.ids)
        bits.append(struct.pack("<d", float(out.plan.count_confidence or 0.0)))
    return {
        "torch_capability": str(torch.backends.cpu.get_cpu_capability()),
        "answers_ids": _digest(repr(ids).encode()),
        "answers_bits": _digest(*bits),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=60, help="physics steps (default 60)")
    parser.add_argument("--queries", type=int, default=8, help="model queries (default 8)")
    parser.add_argument("--no-sim", dest="sim", action="store_false", help="answers only")
    parser.add_argument("--json", type=Path, default=None, help="also write the fingerprint here")
    args = parser.parse_args()
    result: dict[str, Any] = {
        "cpu": _cpu_model(),
        "MKL_CBWR": os.environ.get("MKL_CBWR", "(unset)"),
        "ATEN_CPU_CAPABILITY": os.environ.get("ATEN_CPU_CAPABILITY", "(unset)"),
    }
    result |= answer_fingerprint(args.queries)
    if args.sim:
        result |= sim_fingerprint(args.steps)
    for key, value in result.items():
        print(f"{key:20s} {value}")
    if args.json is not None:
        tmp = args.json.with_name(args.json.name + ".tmp")
        tmp.write_text(json.dumps(result, indent=1) + "\n")
        os.replace(tmp, args.json)


if __name__ == "__main__":
    main()
