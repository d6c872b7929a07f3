"""Draw a query's plan over the policy image with numpy (points, polylines) and a text bar.

Plan points are on the 256 x 256 model grid (``x`` column, ``y`` row) and are scaled to the
image. Markers leave the object under them visible: a subtask goal is a hollow ring, the grip
site a thin cross open at its centre. Numbered labels are laid out so they never overlap
(:mod:`spr_reference.viz.layout`). A ``banner`` (a fault's moment) is a band across the top.
Text uses Pillow's built-in bitmap font (Pillow comes with imageio; no font files).

Example:
    >>> import numpy as np
    >>> frame = annotate_frame(np.zeros((128, 128, 3), np.uint8), FrameInfo(step=0, instruction="lift"))
    >>> frame.shape[1], frame.dtype
    (384, dtype('uint8'))
"""

from __future__ import annotations

import functools
import itertools
from dataclasses import dataclass, field
from typing import Any, Final

import numpy as np
from numpy.typing import NDArray

__all__ = ["COLORS", "FrameInfo", "annotate_frame", "draw_cross", "draw_disc", "draw_polyline", "draw_ring"]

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
        banner: a line shown across the top of the image (``"fault: gripper forced open..."``).
    """

    step: int
    instruction: str
    count: int | None = None
    subtasks: tuple[tuple[int, int, str], ...] = ()
    trajectory: tuple[tuple[int, int], ...] = ()
    grip: tuple[int, int] | None = None
    status: str = "normal"
    events: tuple[str, ...] = field(default_factory=tuple)
    banner: str | None = None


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


def draw_ring(
    img: NDArray[np.uint8],
    x: float,
    y: float,
    radius: float,
    color: tuple[int, int, int],
    thickness: float = 1.5,
) -> None:
    """Draw a circle of ``radius`` (its outer edge), ``thickness`` pixels wide, hollow (in place)."""
    h, w = img.shape[:2]
    r = int(np.ceil(radius))
    x0, x1 = max(0, int(x) - r), min(w, int(x) + r + 1)
    y0, y1 = max(0, int(y) - r), min(h, int(y) + r + 1)
    if x0 >= x1 or y0 >= y1:
        return
    yy, xx = np.mgrid[y0:y1, x0:x1]
    d2 = (xx - x) ** 2 + (yy - y) ** 2
    img[y0:y1, x0:x1][(d2 <= radius**2) & (d2 >= max(0.0, radius - thickness) ** 2)] = color


def draw_cross(
    img: NDArray[np.uint8], x: float, y: float, arm: float, gap: float, color: tuple[int, int, int]
) -> None:
    """Draw a diagonal cross, one pixel wide, whose arms run from ``gap`` to ``arm`` pixels off the
    centre, so the centre stays visible (in place; clipped)."""
    h, w = img.shape[:2]
    for d in range(int(np.ceil(gap)), int(arm) + 1):
        for sx, sy in ((1, 1), (1, -1), (-1, 1), (-1, -1)):
            c, r = round(x + sx * d), round(y + sy * d)
            if 0 <= c < w and 0 <= r < h:
                img[r, c] = color


def draw_polyline(
    img: NDArray[np.uint8], points: list[tuple[float, float]], color: tuple[int, int, int], width: float = 1.5
) -> None:
    """Draw connected segments through ``(x, y)`` points (in place), as dense discs."""
    for (xa, ya), (xb, yb) in itertools.pairwise(points):
        n = int(max(abs(xb - xa), abs(yb - ya))) + 1
        for t in np.linspace(0.0, 1.0, n + 1):
            draw_disc(img, xa + t * (xb - xa), ya + t * (yb - ya), width, color)


@functools.cache
def _font(size: int) -> Any:
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # Pillow < 10.1 has one fixed-size bitmap font
        return ImageFont.load_default()


def _text_box(text: str, size: int, stroke: int) -> tuple[int, int, int, int]:
    """The box the text covers when drawn at ``(0, 0)``: ``(left, top, right, bottom)``."""
    return tuple(_font(size).getbbox(text, stroke_width=stroke))  # type: ignore[return-value]


def _text(
    img: NDArray[np.uint8], lines: list[str], origin: tuple[int, int], size: int, stroke: int = 0
) -> NDArray[np.uint8]:
    from PIL import Image, ImageDraw

    pil = Image.fromarray(img)
    draw = ImageDraw.Draw(pil)
    font = _font(size)
    x, y = origin
    for line in lines:
        draw.text((x, y), line, fill=COLORS["text"], font=font, stroke_width=stroke, stroke_fill=(0, 0, 0))
        y += size + 3
    return np.asarray(pil)


def _banner(img: NDArray[np.uint8], text: str, size: int) -> NDArray[np.uint8]:
    """A band across the top in the fault colour, the image faintly visible through it."""
    band = size + 8
    top = img[:band].astype(np.float32) * 0.35 + np.asarray(COLORS["fault"], np.float32) * 0.65
    img = img.copy()
    img[:band] = top.astype(np.uint8)
    return _text(img, [text[: img.shape[1] // (size // 2 + 1)]], (6, 3), size, stroke=1)


def _labels(
    img: NDArray[np.uint8], points: list[tuple[float, float]], radius: float, size: int
) -> NDArray[np.uint8]:
    """Number the subtask points 1, 2, ... with labels laid out so none overlaps another."""
    from spr_reference.viz.layout import place_labels

    stroke = 2
    boxes = [_text_box(str(i), size, stroke) for i in range(1, len(points) + 1)]
    sizes = [(float(r - left), float(b - t)) for left, t, r, b in boxes]
    rings = [(x - radius, y - radius, x + radius, y + radius) for x, y in points]
    bounds = (float(img.shape[1]), float(img.shape[0]))
    corners = place_labels(points, sizes, bounds, gap=radius + 2, avoid=rings)
    for i, ((cx, cy), (left, t, _, _)) in enumerate(zip(corners, boxes, strict=True), start=1):
        img = _text(img, [str(i)], (round(cx - left), round(cy - t)), size, stroke=stroke)
    return img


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
        draw_polyline(img, traj, COLORS["trajectory"], width=max(1.0, width / 400))
        for x, y in traj:
            draw_disc(img, x, y, radius * 0.4, COLORS["trajectory"])
    points = [(x * px, y * px) for x, y, _ in info.subtasks]
    for x, y in points:  # hollow rings, outlined in black: the object under them stays visible
        draw_ring(img, x, y, radius + 1.0, (0, 0, 0), thickness=3.0)
        draw_ring(img, x, y, radius, COLORS["subtask"], thickness=1.5)
    if info.grip is not None:
        gx, gy = info.grip[0] * px, info.grip[1] * px
        draw_cross(img, gx, gy, arm=radius * 1.2, gap=radius * 0.5, color=COLORS["grip"])
    font = max(10, width // 32)
    if points:
        img = _labels(img, points, radius, font + 2)
    if info.banner:
        img = _banner(img, info.banner, font)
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
