"""Draw a query's plan over the policy image with numpy (points, polylines) and a text bar.

Plan points are on the 256 x 256 model grid (``x`` column, ``y`` row) and are scaled to the
image. Text uses Pillow's built-in bitmap font (Pillow comes with imageio; no font files).

Example:
    >>> import numpy as np
    >>> frame = annotate_frame(np.zeros((128, 128, 3), np.uint8), FrameInfo(step=0, instruction="lift"))
    >>> frame.shape[1], frame.dtype
    (384, dtype('uint8'))
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from typing import Final

import numpy as np
from numpy.typing import NDArray

__all__ = ["COLORS", "FrameInfo", "annotate_frame", "draw_disc", "draw_polyline"]

COLORS: Final = {
    "subtask": (255, 210, 0),
    "trajectory": (0, 220, 255),
    "grip": (255, 60, 200),
    "normal": (40, 40, 40),
    "rewind": (200, 30, 30),
    "anomaly": (230, 120, 0),
    "fault": (120, 60, 160),
    "text": (255, 255, 255),
}
"""RGB colours of the overlay."""

GRID: Final = 256


@dataclass(frozen=True)
class FrameInfo:
    """What to draw on one frame.

    Attributes:
        step: the control step.
        instruction: the instruction in force.
        count: the remaining-subtask count of the plan in force.
        subtasks: ``(x, y, label)`` per subtask goal, on the 256 grid.
        trajectory: the planned trajectory, on the 256 grid.
        grip: the true grip site on the 256 grid (``None`` off-screen).
        status: ``"normal"``, ``"rewind"``, ``"anomaly"`` or ``"fault"`` (colours the bar).
        events: short lines shown in the bar (``"count_regression fired"``...).
    """

    step: int
    instruction: str
    count: int | None = None
    subtasks: tuple[tuple[int, int, str], ...] = ()
    trajectory: tuple[tuple[int, int], ...] = ()
    grip: tuple[int, int] | None = None
    status: str = "normal"
    events: tuple[str, ...] = field(default_factory=tuple)


def draw_disc(img: NDArray[np.uint8], x: float, y: float, radius: float, color: tuple[int, int, int]) -> None:
    """Fill a disc centred at column ``x``, row ``y`` (in place; clipped at the border)."""
    h, w = img.shape[:2]
    r = int(np.ceil(radius))
    x0, x1 = max(0, int(x) - r), min(w, int(x) + r + 1)
    y0, y1 = max(0, int(y) - r), min(h, int(y) + r + 1)
    if x0 >= x1 or y0 >= y1:
        return
    yy, xx = np.mgrid[y0:y1, x0:x1]
    mask = (xx - x) ** 2 + (yy - y) ** 2 <= radius**2
    img[y0:y1, x0:x1][mask] = color


def draw_polyline(
    img: NDArray[np.uint8], points: list[tuple[float, float]], color: tuple[int, int, int], width: float = 1.5
) -> None:
    """Draw connected segments through ``(x, y)`` points (in place), as dense discs."""
    for (xa, ya), (xb, yb) in itertools.pairwise(points):
        n = int(max(abs(xb - xa), abs(yb - ya))) + 1
        for t in np.linspace(0.0, 1.0, n + 1):
            draw_disc(img, xa + t * (xb - xa), ya + t * (yb - ya), width, color)


def _text(
    img: NDArray[np.uint8], lines: list[str], origin: tuple[int, int], size: int, stroke: int = 0
) -> NDArray[np.uint8]:
    from PIL import Image, ImageDraw, ImageFont

    pil = Image.fromarray(img)
    draw = ImageDraw.Draw(pil)
    try:
        font = ImageFont.load_default(size=size)
    except TypeError:  # Pillow < 10.1 has one fixed-size bitmap font
        font = ImageFont.load_default()
    x, y = origin
    for line in lines:
        draw.text((x, y), line, fill=COLORS["text"], font=font, stroke_width=stroke, stroke_fill=(0, 0, 0))
        y += size + 3
    return np.asarray(pil)


def annotate_frame(image: NDArray[np.uint8], info: FrameInfo, *, width: int = 384) -> NDArray[np.uint8]:
    """The image scaled to ``width`` (nearest neighbour) with the plan drawn over it and a bar below.

    Args:
        image: the policy image ``(H, W, 3)`` uint8 (policy orientation).
        info: what to draw.
        width: output width in pixels (the height keeps the aspect ratio, plus the bar).
    """
    src = np.asarray(image, dtype=np.uint8)
    h, w = src.shape[:2]
    scale = width / w
    rows = (np.arange(round(h * scale)) / scale).astype(int).clip(0, h - 1)
    cols = (np.arange(width) / scale).astype(int).clip(0, w - 1)
    img = np.ascontiguousarray(src[rows][:, cols])
    px = width / GRID
    radius = max(3.0, width / 80)
    if info.trajectory:
        traj = [(x * px, y * px) for x, y in info.trajectory]
        draw_polyline(img, traj, COLORS["trajectory"], width=max(1.5, width / 250))
        for x, y in traj:
            draw_disc(img, x, y, radius * 0.6, COLORS["trajectory"])
    labels = []
    for i, (x, y, label) in enumerate(info.subtasks, start=1):
        draw_disc(img, x * px, y * px, radius + 1.5, (0, 0, 0))
        draw_disc(img, x * px, y * px, radius, COLORS["subtask"])
        labels.append((x * px, y * px, str(i)))
        del label
    if info.grip is not None:
        gx, gy = info.grip[0] * px, info.grip[1] * px
        for d in range(-int(radius * 1.5), int(radius * 1.5) + 1):
            draw_disc(img, gx + d, gy + d, 1.2, COLORS["grip"])
            draw_disc(img, gx + d, gy - d, 1.2, COLORS["grip"])
    font = max(10, width // 32)
    for x, y, text in labels:
        img = _text(img, [text], (int(x + radius + 2), int(y - font)), font + 2, stroke=2)
    bar_lines = [
        f"step {info.step}   remaining subtasks: {'-' if info.count is None else info.count}",
        f"instruction: {info.instruction}",
        *[f"> {e}" for e in info.events[-2:]],
    ]
    bar_lines += [""] * (4 - len(bar_lines))  # a fixed height, so every frame has the same size
    bar = np.zeros((len(bar_lines) * (font + 3) + 8, width, 3), dtype=np.uint8)
    bar[:] = COLORS.get(info.status, COLORS["normal"])
    bar = _text(bar, bar_lines, (6, 4), font)
    legend = "  ".join(f"{i}: {s[2]}" for i, s in enumerate(info.subtasks, start=1)) or "no plan"
    strip = np.full((font + 8, width, 3), 20, dtype=np.uint8)
    bar = np.concatenate([_text(strip, [legend[: width // (font // 2 + 1)]], (6, 3), font), bar])
    return np.concatenate([img, bar])
