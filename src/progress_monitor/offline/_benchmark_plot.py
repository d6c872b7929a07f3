"""The detection benchmark's figure: ROC curves with each configuration's point, and detection times."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from progress_monitor._extras import install_hint
from progress_monitor.atomic import atomic_path

if TYPE_CHECKING:  # annotations only: the benchmark imports this module when it draws
    from progress_monitor.offline._benchmark import DetectionBenchmark, DetectionRow

__all__ = ["plot_benchmark"]


def _type_of(name: str) -> str:
    return name.split(" ")[0]


def plot_benchmark(bench: DetectionBenchmark, path: str | Path) -> Path:
    """Draw the ROC curves with every configuration's (FPR, TPR) point (left) and each configuration's
    detection time as a fraction of the episode (right) into a PNG (matplotlib).

    Raises:
        ImportError: matplotlib is missing (the message says what to install).
    """
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise ImportError(f"plotting needs matplotlib: {install_hint('plot')}") from None
    types = list(dict.fromkeys(_type_of(c.name) for c in bench.curves))
    color = {t: f"C{i % 10}" for i, t in enumerate(types)}
    fig, (roc, time) = plt.subplots(1, 2, figsize=(13, 7.5), gridspec_kw={"width_ratios": [1.25, 1]})
    for curve in bench.curves:
        if curve.points:
            xs = [0.0, *(p[1] for p in curve.points)]
            ys = [0.0, *(p[2] for p in curve.points)]
            style = "-" if "[chain" not in curve.name else "--"
            roc.plot(xs, ys, style, marker=".", color=color[_type_of(curve.name)],
                     label=f"{curve.name} (AUC {curve.auc:.2f})")  # fmt: skip
    shown = [r for r in bench.rows if r.config is not None and r.fpr is not None and r.tpr is not None]

    def look(row: DetectionRow) -> tuple[str, str]:
        fixed = {"preset": ("s", "black"), "calibrated together": ("P", "black")}
        return fixed.get(row.kind, ("*", color.get(_type_of(row.name), "grey")))

    for row in shown:
        marker, c = look(row)
        roc.scatter([row.fpr], [row.tpr], marker=marker, s=90, color=c, edgecolor="white", zorder=3,
                    label=f"{row.name}")  # fmt: skip
    roc.axvline(bench.alpha, color="grey", linestyle=":", linewidth=1)
    roc.set(
        xlabel="false-alarm rate on successes (test)",
        ylabel="failures detected (test)",
        xlim=(-0.02, 1.02),
        ylim=(-0.02, 1.02),
        title=f"ROC on {bench.test_episodes} held-out rollouts (dotted: alpha = {bench.alpha:g})",
    )
    handles, labels = roc.get_legend_handles_labels()
    fig.legend(handles, labels, fontsize=7, loc="lower center", ncol=3, frameon=False)
    timed = [r for r in shown if r.fraction is not None]
    names = [r.name.replace(" (calibrated together)", " (together)") for r in timed]
    time.barh(range(len(timed)), [r.fraction for r in timed], color=[look(r)[1] for r in timed])
    time.set_yticks(range(len(timed)), names, fontsize=6)
    time.invert_yaxis()
    time.set(xlim=(0, 1), xlabel="first firing on detected failures, fraction of the episode (mean)",
             title="detection time")  # fmt: skip
    fig.subplots_adjust(left=0.06, right=0.98, top=0.94, bottom=0.24, wspace=0.55)
    out = Path(path)
    try:
        with atomic_path(out) as tmp:  # never a half-written figure
            fig.savefig(tmp, dpi=130, format="png")
    finally:
        plt.close(fig)
    return out
