"""Curation speed (label computation, no image I/O) against a naive per-frame baseline; and the
pixel error of the image-based grip locator against the exact track on rendered demos.

Label computation is everything the pipeline does from an in-memory episode to its label arrays:
gripper segmentation, template descriptions, outlier interpolation, the per-subtask median filter,
discretisation, per-frame labels and rewind labels (``CurationPipeline.curate``). The baseline is
the same labels computed one frame at a time in plain Python (``labels_reference``), over the
same smoothed tracks. Writing the target text (``Plan`` + ``format_plan``) is timed separately.

Run:  python benchmarks/bench_curation.py [--demos 200] [--frames 300] [--repeats 5] [--json out.json]
      python benchmarks/bench_curation.py --locator demos.hdf5 [--calibration-demos 2]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from progress_monitor import format_plan
from spr_reference.curation import CurationPipeline, DemoEpisode, GoalSpec, LabelConfig, TaskStructure
from spr_reference.curation.labels_reference import reference_frame_labels


def synthetic_demos(n_demos: int, n_frames: int, seed: int = 0) -> list[DemoEpisode]:
    """Pick-and-place demos with 3 goals, a noisy track with a few outliers, random actions."""
    rng = np.random.default_rng(seed)
    phase = n_frames // 7
    grip = np.r_[np.tile(np.r_[-np.ones(phase), np.ones(phase)], 3), -np.ones(n_frames - 6 * phase)]
    goals = tuple(GoalSpec("on", f"object {i}", f"target {i}") for i in range(3))
    out = []
    for d in range(n_demos):
        knots = rng.uniform(20, 230, size=(8, 2))
        t = np.linspace(0, 7, n_frames)
        track = np.c_[np.interp(t, np.arange(8), knots[:, 0]), np.interp(t, np.arange(8), knots[:, 1])]
        track += rng.normal(0, 0.7, track.shape)
        spikes = rng.choice(n_frames, 3, replace=False)
        track[spikes] += rng.uniform(-60, 60, (3, 2))
        actions = np.c_[rng.uniform(-1, 1, (n_frames, 6)), grip]
        out.append(
            DemoEpisode(
                f"demo_{d}", "put everything away", actions, grip_pixels=track, task=TaskStructure(goals)
            )
        )
    return out


def _best(fn: Any, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def bench_labels(args: argparse.Namespace) -> dict[str, Any]:
    episodes = synthetic_demos(args.demos, args.frames)
    pipeline = CurationPipeline(labels=LabelConfig(chunk=8))
    curated = [pipeline.curate(ep) for ep in episodes]
    n_forward = sum(ep.length for ep in episodes)
    n_rewind = sum(len(c.rewind) for c in curated if c.rewind is not None)
    n_frames = n_forward + n_rewind

    def vectorised() -> None:
        for ep in episodes:
            pipeline.curate(ep)

    def naive() -> None:  # the same per-frame labels, one frame at a time (forward frames only)
        for c in curated:
            ends = [s.end for s in c.segments]
            for t in range(c.episode.length):
                reference_frame_labels(c.points, ends, c.episode.actions, pipeline.labels, t)

    def text() -> None:
        for c in curated[: max(1, len(curated) // 10)]:
            for plan in c.forward.plans():
                format_plan(plan)

    text_frames = sum(c.episode.length for c in curated[: max(1, len(curated) // 10)])
    t_vec = _best(vectorised, args.repeats)
    t_naive = _best(naive, max(1, args.repeats // 2))
    t_text = _best(text, max(1, args.repeats // 2))
    return {
        "frames": n_frames,
        "vectorised_frames_per_s": n_frames / t_vec,
        "naive_frames_per_s": n_forward / t_naive,
        "speedup": (n_frames / t_vec) / (n_forward / t_naive),
        "text_frames_per_s": text_frames / t_text,
    }


def bench_locator(path: Path, calibration_demos: int) -> dict[str, Any]:
    from spr_reference.curation import TemplateLocator, read_hdf5_episodes

    episodes = read_hdf5_episodes(path)
    if len(episodes) <= calibration_demos or episodes[0].frames is None:
        sys.exit(f"{path}: need more than {calibration_demos} demos recorded with images")
    size = episodes[0].frames.shape[2]
    calib, test = episodes[:calibration_demos], episodes[calibration_demos:]
    frames = np.concatenate([ep.frames for ep in calib])
    pixels = np.concatenate([ep.grip_pixels * np.array(ep.frames.shape[2:0:-1]) / 256 for ep in calib])
    locator = TemplateLocator.fit(frames, pixels)
    errors = []
    start = time.perf_counter()
    for ep in test:
        found = locator.locate(ep.frames) * 256 / size
        errors.append(np.linalg.norm(found - (ep.grip_pixels + 0.5), axis=1))
    elapsed = time.perf_counter() - start
    err = np.concatenate(errors)
    lost = int(np.isnan(err).sum())
    err = err[np.isfinite(err)]
    return {
        "file": str(path),
        "image_size": size,
        "calibration_demos": calibration_demos,
        "test_demos": len(test),
        "test_frames": int(len(err) + lost),
        "lost_frames": lost,
        "median_px": float(np.median(err)),
        "mean_px": float(np.mean(err)),
        "p90_px": float(np.percentile(err, 90)),
        "max_px": float(np.max(err)),
        "within_5px": float(np.mean(err <= 5.0)),
        "ms_per_frame": 1000 * elapsed / max(1, len(err) + lost),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--demos", type=int, default=200)
    parser.add_argument("--frames", type=int, default=300)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--locator", type=Path, default=None, help="measure the locator on this demo file")
    parser.add_argument("--calibration-demos", type=int, default=2)
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args()
    if args.locator is not None:
        result = bench_locator(args.locator, args.calibration_demos)
        print(
            f"template locator on {result['test_demos']} demos ({result['test_frames']} frames, "
            f"{result['image_size']} px, fitted on {result['calibration_demos']}): error on the 256 grid "
            f"median {result['median_px']:.2f}, mean {result['mean_px']:.2f}, p90 {result['p90_px']:.2f}, "
            f"max {result['max_px']:.2f} px; {100 * result['within_5px']:.0f}% within 5 px; "
            f"{result['lost_frames']} lost; {result['ms_per_frame']:.1f} ms/frame"
        )
    else:
        result = bench_labels(args)
        print(
            f"labels ({result['frames']} frames incl. rewind): "
            f"vectorised {result['vectorised_frames_per_s']:,.0f} frames/s; "
            f"naive per-frame {result['naive_frames_per_s']:,.0f} frames/s (x{result['speedup']:.1f}); "
            f"target text (Plan + format_plan) {result['text_frames_per_s']:,.0f} frames/s"
        )
    if args.json is not None:
        args.json.write_text(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
