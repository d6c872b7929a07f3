"""Offscreen frame cost on llvmpipe: what a 128 px LIBERO frame costs, and what changes it.

Usage::

    MUJOCO_GL=egl PYTHONPATH=src python benchmarks/bench_frames.py --rounds 3 --frames 12 [--json out.json]

Part 1, in one process (``libero_object/0`` with the wrist camera; ``--frames`` frames per variant
and camera per round, the variants taking turns within each round, a few seeded control steps
between frames): the CPU time of a frame (process time, llvmpipe's threads included) and its wall
time, for

- ``robosuite``: ``sim.render`` as the harness called it before (the baseline);
- ``harness``: ``SimEnv.render`` today (:func:`spr_reference.sim.frames.render_raw`, geoms outside
  the view left out);
- pixel-changing variants: ``msaa0`` (no multisampling), ``harness_msaa0`` (``SimEnv.render``
  without multisampling: the frames of a model trained on them, ``ModelConfig.render_samples =
  0``), ``size16`` (a 16 px frame, the cost of the triangles alone);
- settings that turned out not to matter here: ``buffer128`` (a 128 x 128 offscreen buffer instead
  of 640 x 480), ``no_reflection``/``no_skybox``/``no_shadow`` (render flags off).

Each variant's figure is the median over rounds of its median per round; each ratio is the median
over rounds of ``baseline / variant`` within the round (so load changes hit both alike), and
``pixels`` counts the differing pixel channels against the baseline (0: bit-identical).

Part 2, llvmpipe's rasteriser threads (``LP_NUM_THREADS``): child processes render the same
frames with each setting, one child at a time and then two at once (the two evaluation workers),
the settings taking turns; CPU and wall time per frame and a hash of every frame (equal hashes:
identical pixels).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np

CAMERAS = ("agentview", "robot0_eye_in_hand")
TASK = "libero_object/0"


def _env(size: int) -> Any:
    from spr_reference.sim.env import EnvConfig, make_env

    env = make_env(TASK, EnvConfig(image_size=size, wrist=True))
    env.reset(0, render=False)
    return env


def _states(env: Any, n: int, seed: int = 0) -> list[Any]:
    """``n`` simulator states a few seeded random control steps apart (the frames' scenes)."""
    rng = np.random.default_rng(seed)
    states = []
    for _ in range(n):
        for _ in range(4):
            env.step(rng.uniform(-0.5, 0.5, 7))
        states.append(env.get_state())
    return states


def _timed(fn: Callable[[], Any]) -> tuple[float, float, Any]:
    wall, cpu = time.perf_counter(), time.process_time()
    out = fn()
    return time.perf_counter() - wall, time.process_time() - cpu, out


def _set_buffer(env: Any, width: int, height: int, samples: int) -> None:
    model = env.sim.model._model
    context = env.sim._render_context_offscreen
    model.vis.global_.offwidth, model.vis.global_.offheight = width, height
    model.vis.quality.offsamples = samples
    context.gl_ctx.make_current()
    context.con.free()
    context._set_mujoco_context_and_buffers()


def in_process(rounds: int, frames: int, size: int) -> dict[str, Any]:
    """Part 1: the variants of one process, taking turns."""
    import mujoco

    from spr_reference.sim.camera import to_policy_image
    from spr_reference.sim.frames import render_raw

    env = _env(size)
    states = _states(env, frames)
    context = env.sim._render_context_offscreen
    model = env.sim.model._model
    default_buffer = (model.vis.global_.offwidth, model.vis.global_.offheight, model.vis.quality.offsamples)
    flag = mujoco.mjtRndFlag

    def robosuite(cam: str, side: int = size) -> Any:
        context.gl_ctx.make_current()
        return to_policy_image(env.sim.render(camera_name=cam, width=side, height=side))

    def with_flag(index: int) -> Callable[[str], Any]:
        def render(cam: str) -> Any:
            old = context.scn.flags[index]
            context.scn.flags[index] = 0
            try:
                return robosuite(cam)
            finally:
                context.scn.flags[index] = old

        return render

    variants: dict[str, tuple[Callable[[], None], Callable[[str], Any]]] = {
        "robosuite": (lambda: None, robosuite),
        "harness": (lambda: None, env.render),
        "unculled": (
            lambda: None,
            lambda cam: to_policy_image(render_raw(env.sim, cam, size, size, cull=False)),
        ),
        "buffer128": (lambda: _set_buffer(env, size, size, default_buffer[2]), robosuite),
        "msaa0": (lambda: _set_buffer(env, *default_buffer[:2], 0), robosuite),
        "harness_msaa0": (lambda: _set_buffer(env, *default_buffer[:2], 0), env.render),
        "size16": (lambda: None, lambda cam: robosuite(cam, 16)),
        "no_reflection": (lambda: None, with_flag(flag.mjRND_REFLECTION)),
        "no_skybox": (lambda: None, with_flag(flag.mjRND_SKYBOX)),
        "no_shadow": (lambda: None, with_flag(flag.mjRND_SHADOW)),
    }
    reference: dict[tuple[str, int], Any] = {}
    per_round: dict[str, dict[str, list[tuple[float, float]]]] = {
        v: {c: [] for c in CAMERAS} for v in variants
    }
    pixels: dict[str, dict[str, int]] = {v: dict.fromkeys(CAMERAS, 0) for v in variants}
    for _ in range(rounds):
        for name, (setup, render) in variants.items():
            setup()
            for cam in CAMERAS:
                env.set_state(states[0])
                render(cam)  # warm (a new buffer, a first use)
                times = []
                for k, state in enumerate(states):
                    env.set_state(state)
                    wall, cpu, image = _timed(lambda cam=cam, render=render: render(cam))  # type: ignore[misc]
                    times.append((wall, cpu))
                    key = (cam, k)
                    if name == "robosuite":
                        reference.setdefault(key, image)
                    elif image.shape == reference[key].shape:
                        pixels[name][cam] += int(np.count_nonzero(image != reference[key]))
                    else:
                        pixels[name][cam] = -1  # another size: not comparable
                per_round[name][cam].append(
                    (float(np.median([t[0] for t in times])), float(np.median([t[1] for t in times])))
                )
            _set_buffer(env, *default_buffer)
    env.close()
    rows: dict[str, Any] = {}
    for name in variants:
        row: dict[str, Any] = {}
        for cam in CAMERAS:
            mine, base = per_round[name][cam], per_round["robosuite"][cam]
            row[cam] = {
                "cpu_ms": round(1000 * float(np.median([t[1] for t in mine])), 2),
                "wall_ms": round(1000 * float(np.median([t[0] for t in mine])), 2),
                "speedup_cpu": round(
                    float(np.median([b[1] / m[1] for b, m in zip(base, mine, strict=True)])), 3
                ),
                "speedup_wall": round(
                    float(np.median([b[0] / m[0] for b, m in zip(base, mine, strict=True)])), 3
                ),
                "pixels": pixels[name][cam],
            }
        rows[name] = row
    return rows


def child(frames: int, size: int) -> dict[str, Any]:
    """Part 2's child: harness frames of both cameras; per-frame medians and a hash of the pixels."""
    env = _env(size)
    states = _states(env, frames)
    for cam in CAMERAS:
        env.render(cam)
    digest = hashlib.sha256()
    walls, cpus = [], []
    for state in states:
        env.set_state(state)
        for cam in CAMERAS:
            wall, cpu, image = _timed(lambda cam=cam: env.render(cam))  # type: ignore[misc]
            walls.append(wall)
            cpus.append(cpu)
            digest.update(image.tobytes())
    env.close()
    return {
        "cpu_ms": 1000 * float(np.median(cpus)),
        "wall_ms": 1000 * float(np.median(walls)),
        "sha256": digest.hexdigest(),
    }


def _children(setting: str, copies: int, frames: int, size: int) -> list[dict[str, Any]]:
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    env.pop("LP_NUM_THREADS", None)
    if setting != "default":
        env["LP_NUM_THREADS"] = setting
    command = [sys.executable, __file__, "--child", "--frames", str(frames), "--size", str(size)]
    procs = [subprocess.Popen(command, env=env, stdout=subprocess.PIPE, text=True) for _ in range(copies)]
    outs = [p.communicate()[0] for p in procs]
    if any(p.returncode for p in procs):
        raise RuntimeError(f"a child with LP_NUM_THREADS={setting} failed")
    return [json.loads(out.strip().splitlines()[-1]) for out in outs]


def threads(settings: list[str], rounds: int, frames: int, size: int) -> dict[str, Any]:
    """Part 2: ``LP_NUM_THREADS`` settings, 1 and 2 concurrent children, taking turns."""
    out: dict[str, Any] = {}
    for copies in (1, 2):
        runs: dict[str, list[list[dict[str, Any]]]] = {s: [] for s in settings}
        for _ in range(rounds):
            for setting in settings:
                runs[setting].append(_children(setting, copies, frames, size))
        base = settings[0]
        table = {}
        for setting in settings:
            cpu = [float(np.mean([c["cpu_ms"] for c in r])) for r in runs[setting]]
            wall = [float(np.mean([c["wall_ms"] for c in r])) for r in runs[setting]]
            base_cpu = [float(np.mean([c["cpu_ms"] for c in r])) for r in runs[base]]
            base_wall = [float(np.mean([c["wall_ms"] for c in r])) for r in runs[base]]
            table[setting] = {
                "cpu_ms": round(float(np.median(cpu)), 2),
                "wall_ms": round(float(np.median(wall)), 2),
                "speedup_cpu": round(
                    float(np.median([b / m for b, m in zip(base_cpu, cpu, strict=True)])), 3
                ),
                "speedup_wall": round(
                    float(np.median([b / m for b, m in zip(base_wall, wall, strict=True)])), 3
                ),
                "hashes": sorted({c["sha256"][:16] for r in runs[setting] for c in r}),
            }
        out[f"{copies}_process" + ("es" if copies > 1 else "")] = table
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--frames", type=int, default=12)
    parser.add_argument("--size", type=int, default=128)
    parser.add_argument("--threads", default="default,1,0", help="LP_NUM_THREADS settings of part 2")
    parser.add_argument("--skip-threads", action="store_true", help="part 1 only")
    parser.add_argument("--json", default=None)
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    os.environ.setdefault("MUJOCO_GL", "egl")
    if args.child:
        sys.stdout.write(json.dumps(child(args.frames, args.size)) + "\n")
        return 0
    result: dict[str, Any] = {
        "task": TASK,
        "size": args.size,
        "lp_num_threads_env": os.environ.get("LP_NUM_THREADS"),
        "in_process": in_process(args.rounds, args.frames, args.size),
    }
    if not args.skip_threads:
        result["lp_num_threads"] = threads(args.threads.split(","), args.rounds, args.frames, args.size)
    text = json.dumps(result, indent=2)
    if args.json:
        with open(args.json, "w", encoding="utf-8") as stream:
            stream.write(text + "\n")
    sys.stdout.write(text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
