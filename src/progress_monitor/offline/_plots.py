"""A PNG timeline of replayed episodes: what the model said, what each configuration did.

Each episode gets two panels sharing the query axis:

- **count**: the remaining-subtask count read at each query (a step line), the recorded rewinds
  shaded (queries answered under the rewind instruction; a dashed line where one started), and one
  row of markers per configuration, the marker's shape naming the detector that fired
  (``v`` count regression, ``s`` trajectory stagnation, ``o`` anything else);
- **trajectory**: the x and y of the planned trajectory's first and last points, so a stagnation
  firing shows as flat lines before it.

The title says the episode's outcome and what the first configuration did (``missed``,
``false alarm``...). Axes are integer. matplotlib is optional (the ``plot`` extra:
``pip install -e ".[plot]"`` from a clone) and imported only when a plot is drawn.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from progress_monitor._extras import install_hint
from progress_monitor.atomic import atomic_path
from progress_monitor.offline._replay import EpisodeReplay

__all__ = ["plot_timeline"]

_DETECTOR_MARKERS = {"count_regression": "v", "trajectory_stagnation": "s"}
_OTHER_MARKER = "o"
_REWIND_COLOUR = "#f4c27a"


def _pyplot() -> Any:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        from matplotlib.ticker import MaxNLocator
    except ImportError:
        raise ImportError(f"plotting needs matplotlib: {install_hint('plot')}") from None
    return plt, MaxNLocator


def _spans(flags: Sequence[bool]) -> list[tuple[int, int]]:
    """``(first, last)`` query of every run of true flags."""
    spans: list[tuple[int, int]] = []
    for i, flag in enumerate(flags):
        if flag and spans and spans[-1][1] == i - 1:
            spans[-1] = (spans[-1][0], i)
        elif flag:
            spans.append((i, i))
    return spans


def _title(episode: EpisodeReplay, config: str | None) -> str:
    label = {True: "success", False: "failure", None: "unlabelled"}[episode.success]
    if episode.rescued:
        label = "success after a recorded rewind"
    name = Path(episode.episode_id).name or episode.episode_id  # spr ids are file paths
    name = name if len(name) <= 90 else name[:40] + "..." + name[-47:]
    if config is None or config not in episode.firings:
        return f"{name} ({label})"
    return f"{name} ({label}; {config}: {episode.outcome(config)})"


def _count_panel(ax: Any, episode: EpisodeReplay, names: list[str]) -> None:
    xs = [q for q, c in enumerate(episode.counts) if c is not None]
    ys = [c for c in episode.counts if c is not None]
    ax.step(xs, ys, where="post", color="black", linewidth=1.2, label="count")
    for first, last in _spans(episode.rewinding):
        ax.axvspan(first - 0.5, last + 0.5, color=_REWIND_COLOUR, alpha=0.5, linewidth=0)
    for start in episode.rewinds:
        ax.axvline(start, color="#c77c12", linestyle="--", linewidth=1)
    top = max(ys, default=1) + 0.6
    for i, name in enumerate(names):
        y = top + 0.5 * i  # one row of markers per configuration
        for firing in episode.firings.get(name, ()):
            marker = _DETECTOR_MARKERS.get(firing.detector, _OTHER_MARKER)
            ax.scatter([firing.index], [y], marker=marker, color=f"C{i}", s=36, zorder=3)
    ax.set_ylim(min(ys, default=0) - 0.5, top + 0.5 * len(names))
    ax.set_ylabel("count")


def _trajectory_panel(ax: Any, episode: EpisodeReplay) -> None:
    lines = {"start x": (0, 0, "-"), "start y": (0, 1, "-"), "end x": (-1, 0, ":"), "end y": (-1, 1, ":")}
    for label, (point, axis, style) in lines.items():
        xs = [q for q, t in enumerate(episode.trajectories) if t]
        ys = [t[point][axis] for t in episode.trajectories if t]
        colour = "#1f5fa8" if axis == 0 else "#b8322a"
        ax.plot(xs, ys, style, color=colour, linewidth=1, marker=".", markersize=3, label=label)
    for first, last in _spans(episode.rewinding):
        ax.axvspan(first - 0.5, last + 0.5, color=_REWIND_COLOUR, alpha=0.5, linewidth=0)
    ax.set_ylabel("trajectory px")


def _legend(fig: Any, plt: Any, names: list[str], shown: list[EpisodeReplay]) -> None:
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    handles: list[Any] = [Line2D([], [], color="black", label="count")]
    handles += [Patch(color=f"C{i}", label=f"config {name}") for i, name in enumerate(names)]
    detectors = sorted({f.detector for e in shown for fs in e.firings.values() for f in fs})
    handles += [
        Line2D([], [], linestyle="", marker=_DETECTOR_MARKERS.get(d, _OTHER_MARKER), color="grey", label=d)
        for d in detectors
    ]
    handles.append(Patch(color=_REWIND_COLOUR, alpha=0.5, label="recorded rewind"))
    handles += [
        Line2D([], [], color="#1f5fa8", label="trajectory x (start -, end :)"),
        Line2D([], [], color="#b8322a", label="trajectory y (start -, end :)"),
    ]
    fig.legend(handles=handles, loc="upper center", ncol=min(len(handles), 4), fontsize=7, frameon=False)


def plot_timeline(
    episodes: Iterable[EpisodeReplay], path: str | Path, *, configs: Sequence[str] | None = None
) -> Path:
    """Draw a count panel and a trajectory panel per episode and save them as one PNG.

    Args:
        episodes: replayed episodes, in the order to draw (keep it to a dozen or so). The
            ``progress-monitor replay --plot`` command puts false alarms and misses first.
        path: the PNG file to write.
        configs: the configurations to mark (default: all of the first episode's).

    Returns:
        The path written.

    Raises:
        ImportError: matplotlib is not installed.
        ValueError: ``episodes`` is empty.
    """
    shown = list(episodes)
    if not shown:
        raise ValueError("plot_timeline needs at least one episode")
    plt, integer_ticks = _pyplot()
    names = list(shown[0].firings) if configs is None else list(configs)
    rows = 2 * len(shown)
    ratios = [3, 2] * len(shown)
    height = 3.4 * len(shown) + 1.0
    fig, axes = plt.subplots(
        rows, 1, figsize=(9, height), squeeze=False, gridspec_kw={"height_ratios": ratios}
    )
    for i, episode in enumerate(shown):
        count_ax, traj_ax = axes[2 * i, 0], axes[2 * i + 1, 0]
        _count_panel(count_ax, episode, names)
        _trajectory_panel(traj_ax, episode)
        count_ax.set_title(_title(episode, names[0] if names else None), fontsize=9, loc="left")
        for ax in (count_ax, traj_ax):
            ax.set_xlim(-0.5, max(episode.queries - 0.5, 0.5))
            ax.xaxis.set_major_locator(integer_ticks(integer=True))
            ax.yaxis.set_major_locator(integer_ticks(integer=True, nbins=4))
        traj_ax.set_xlabel("query")
    _legend(fig, plt, names, shown)
    fig.tight_layout(rect=(0, 0, 1, 1 - 0.7 / height))
    out = Path(path)
    try:
        with atomic_path(out) as tmp:
            fig.savefig(tmp, dpi=100, format="png")
    finally:
        plt.close(fig)
    return out
