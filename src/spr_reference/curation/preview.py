"""A picture of one record: its frame with the numbered subtask points and the planned trajectory."""

from __future__ import annotations

import os
import textwrap
from typing import Any

import numpy as np
from numpy.typing import NDArray

from progress_monitor import Plan
from progress_monitor.atomic import atomic_path
from spr_reference.curation.episode import GRID_SIZE

__all__ = ["draw_plan", "write_previews"]


def draw_plan(
    image: NDArray[np.uint8] | None,
    plan: Plan,
    path: str | os.PathLike[str],
    *,
    title: str = "",
) -> None:
    """Write a PNG of ``image`` (any size; shown on the 256 grid) with ``plan`` drawn over it.

    Subtask completion points are numbered circles (1 = next), the trajectory a line with dots from
    the current gripper point (a square) to its end; the count and descriptions go in the caption.

    Example:
        >>> from progress_monitor import Point
        >>> draw_plan(None, Plan(trajectory=(Point(10, 10), Point(90, 60))), "/tmp/p.png")  # doctest: +SKIP
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib import patheffects

    fig, ax = plt.subplots(figsize=(4.2, 4.8), dpi=100)
    shown = np.full((GRID_SIZE, GRID_SIZE, 3), 255, np.uint8) if image is None else image
    ax.imshow(shown, extent=(0, GRID_SIZE, GRID_SIZE, 0), interpolation="nearest")
    if plan.trajectory:
        xy = np.array(plan.trajectory, dtype=float) + 0.5
        ax.plot(xy[:, 0], xy[:, 1], "-o", color="cyan", ms=4, lw=1.5)
        ax.plot(xy[0, 0], xy[0, 1], "s", color="yellow", ms=7, mec="black")
    lines = []
    if plan.count is not None:
        lines.append(f"count {plan.count}")
    for i, sub in enumerate(plan.subtasks or (), 1):
        x, y = sub.point.x + 0.5, sub.point.y + 0.5
        ax.plot(x, y, "o", color="magenta", ms=13, mfc="none", mew=2)
        label = ax.text(x, y, str(i), color="white", ha="center", va="center", fontsize=8, weight="bold")
        label.set_path_effects([patheffects.withStroke(linewidth=2, foreground="black")])
        lines.append(f"{i}. {sub.description or '(point)'} {list(sub.point)}")
    ax.set_xlim(0, GRID_SIZE)
    ax.set_ylim(GRID_SIZE, 0)
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_title(textwrap.shorten(title, 60), fontsize=8)
    caption = "\n".join(textwrap.shorten(line, 60) for line in lines)
    ax.set_xlabel(caption, fontsize=7, loc="left")
    fig.tight_layout()
    try:
        with atomic_path(path) as tmp:
            fig.savefig(tmp, format="png")
    finally:
        plt.close(fig)


def write_previews(dataset: Any, out_dir: str | os.PathLike[str], count: int) -> list[str]:
    """PNG previews of ``count`` records spread evenly over ``dataset``; returns the file paths."""
    os.makedirs(out_dir, exist_ok=True)
    if len(dataset) == 0 or count < 1:
        return []
    picks = sorted(
        set(np.linspace(0, len(dataset) - 1, min(count, len(dataset))).round().astype(int).tolist())
    )
    paths = []
    for index in picks:
        rec = dataset[index]
        path = os.path.join(os.fspath(out_dir), f"record-{index:06d}.png")
        draw_plan(
            rec.image, rec.plan, path, title=f"{rec.demo} frame {rec.frame} ({rec.kind}): {rec.instruction}"
        )
        paths.append(path)
    return paths
