"""A PNG timeline of replayed episodes: the count over queries, with each configuration's firings.

matplotlib is optional (the ``plot`` extra: ``pip install -e ".[plot]"`` from a clone) and imported only
when a plot is drawn.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from progress_monitor._extras import install_hint
from progress_monitor.offline.replay import EpisodeReplay

__all__ = ["plot_timeline"]

_MARKERS = ("v", "^", "s", "D", "o", "P", "X", "*")


def _pyplot() -> Any:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise ImportError(f"plotting needs matplotlib: {install_hint('plot')}") from None
    return plt


def plot_timeline(
    episodes: Iterable[EpisodeReplay], path: str | Path, *, configs: Sequence[str] | None = None
) -> Path:
    """Draw one panel per episode (count over queries, a marker per firing) and save it as PNG.

    Args:
        episodes: replayed episodes (keep it to a dozen or so: one panel each).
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
    plt = _pyplot()
    names = list(shown[0].firings) if configs is None else list(configs)
    fig, axes = plt.subplots(len(shown), 1, figsize=(8, 1.8 * len(shown) + 0.6), sharex=False, squeeze=False)
    for ax, episode in zip(axes[:, 0], shown, strict=True):
        xs = [q for q, c in enumerate(episode.counts) if c is not None]
        ys = [c for c in episode.counts if c is not None]
        ax.step(xs, ys, where="post", color="black", linewidth=1.2, label="count")
        top = max(ys, default=1) + 0.4
        for i, name in enumerate(names):
            marks = [f.index for f in episode.firings.get(name, ())]
            y = top + 0.3 * i  # one row of markers per configuration
            ax.scatter(marks, [y] * len(marks), marker=_MARKERS[i % len(_MARKERS)], label=name, zorder=3)
        ax.set_ylim(min(ys, default=0) - 0.3, top + 0.3 * len(names))
        ax.yaxis.get_major_locator().set_params(integer=True)
        label = {True: "success", False: "failure", None: "unlabelled"}[episode.success]
        ax.set_title(f"{episode.episode_id} ({label})", fontsize=9, loc="left")
        ax.set_ylabel("count")
        ax.set_xlim(-0.5, max(episode.queries - 0.5, 0.5))
    axes[-1, 0].set_xlabel("query")
    axes[0, 0].legend(loc="upper right", fontsize=7, ncol=len(names) + 1)
    fig.tight_layout()
    out = Path(path)
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return out
