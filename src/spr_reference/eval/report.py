"""Write the evaluation report: success table (Markdown, CSV, JSON), drops, rewind stats, the plot.

The statistics are computed once (:func:`spr_reference.eval.stats.summarize`, which is
``results.json``); every other file renders that summary.
"""

from __future__ import annotations

import csv
import io
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from progress_monitor.atomic import atomic_path, atomic_write
from spr_reference.eval.stats import summarize

__all__ = ["write_report"]


def _pct(value: float | None) -> str:
    return "-" if value is None else f"{100 * value:.1f}"


def _markdown(summary: dict[str, Any], not_run: Sequence[str]) -> str:
    rows, drops, rewinds = summary["success"], summary["drops"], summary["rewinds"]
    lines = [
        "# Evaluation results",
        "",
        *([f"Command: `{summary['command']}`", ""] if summary["command"] else []),
        "## Success rate (%, 95% Wilson interval)",
        "",
        "| task | suite | policy | success | 95% CI | n | crashed | resolved as |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        ci = "-" if r["rate"] is None else f"[{_pct(r['ci_low'])}, {_pct(r['ci_high'])}]"
        lines.append(
            f"| {r['task']} | {r['suite']} | {r['policy']} | {_pct(r['rate'])} | {ci} | {r['n']} | "
            f"{r['crashed']} | {r['resolved'] or '-'} |"
        )
    lines += [
        "",
        "## Mean over tasks and drop from nominal (percentage points)",
        "",
        "| suite | policy | tasks | mean success | drop from nominal |",
        "|---|---|---|---|---|",
    ]
    for d in drops:
        drop = "-" if d["drop_pts"] is None else f"{d['drop_pts']:.1f}"
        lines.append(f"| {d['suite']} | {d['policy']} | {d['tasks']} | {_pct(d['mean_rate'])} | {drop} |")
    lines += [
        "",
        "## Rewind statistics (monitored policies)",
        "",
        "| suite | policy | episodes | triggers/episode | episodes with trigger | recovered after rewind "
        "| paired | unneeded (pair succeeded) | rescued (pair failed) | lost (pair succeeded, this failed) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for s in rewinds:

        def opt(key: str, s: dict[str, Any] = s) -> str:
            return "-" if s[key] is None else str(s[key])

        lines.append(
            f"| {s['suite']} | {s['policy']} | {s['episodes']} | {s['triggers_per_episode']:.2f} | "
            f"{s['episodes_with_trigger']} | {s['recovered_after_rewind']} | {s['paired']} | "
            f"{opt('unneeded_trigger_episodes')} | {opt('rescued')} | {opt('lost')} |"
        )
    text = "\n".join(lines) + "\n"
    if summary["crashed"]:
        text += "\n## Crashed episodes\n\n" + "\n".join(
            f"- `{c['job_id']}`: {c['error']}" for c in summary["crashed"]
        )
        text += "\n"
    if not_run:
        text += "\n## Not run\n\n" + "\n".join(f"- {line}" for line in not_run) + "\n"
    return text


def _plot(curves: dict[str, Any], path: Path) -> None:
    """One panel per suite (nominal first): success rate against the episode length limit."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    limits, by_suite = curves["limits"], curves["by_suite"]
    suites = list(by_suite)
    cols = min(4, len(suites))
    rows = -(-len(suites) // cols)
    # at least 6 inches wide, so that the title and a row of policy names fit above one panel
    fig, axes = plt.subplots(rows, cols, figsize=(max(6.0, 3.6 * cols), 3.0 * rows), dpi=120, squeeze=False,
                             sharex=True, sharey=True)  # fmt: skip
    for ax, suite in zip(axes.flat, suites, strict=False):
        for policy, values in by_suite[suite].items():
            ax.plot(limits, [100 * v for v in values], marker="o", markersize=2.5, label=policy)
        ax.set_title(suite, fontsize=10)
        ax.set_ylim(-2, 102)
        ax.grid(alpha=0.3)
    for ax in axes.flat[len(suites) :]:
        ax.set_visible(False)
    for ax in axes[-1]:
        ax.set_xlabel("max episode length (steps)")
    for ax in axes[:, 0]:
        ax.set_ylabel("success rate (%)")
    handles, labels = axes.flat[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=min(2 * cols, 6, len(labels)), frameon=False)
    fig.suptitle("Success vs maximum episode length, per suite")
    fig.tight_layout(rect=(0, 0.16 / rows, 1, 1))
    try:
        with atomic_path(path) as tmp:
            fig.savefig(tmp, format="png", bbox_inches="tight")  # the legend and title never cut
    finally:
        plt.close(fig)


def write_report(
    records: Sequence[dict[str, Any]],
    out: str | Path,
    *,
    command: str | None = None,
    not_run: Sequence[str] = (),
) -> dict[str, Path]:
    """Write ``results.md``, ``results.csv``, ``results.json`` and ``success_vs_length.png`` into ``out``.

    Each file is written atomically: a kill leaves the previous report or the new one.

    Args:
        records: episode records (``episodes.jsonl``), crashed ones included.
        out: the output folder.
        command: the command line, stored in the JSON and the Markdown.
        not_run: cells left out of the run (listed under "Not run" in the Markdown).

    Returns:
        The paths written, by kind.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    summary = summarize(records, command=command)
    paths = {
        "markdown": out / "results.md",
        "csv": out / "results.csv",
        "json": out / "results.json",
        "plot": out / "success_vs_length.png",
    }
    atomic_write(paths["markdown"], _markdown(summary, not_run))
    rows = summary["success"]
    table = io.StringIO(newline="")
    writer = csv.DictWriter(table, fieldnames=list(rows[0]) if rows else ["task"])
    writer.writeheader()
    writer.writerows(rows)
    atomic_write(paths["csv"], table.getvalue())
    if summary["success_vs_length"]["by_suite"]:
        _plot(summary["success_vs_length"], paths["plot"])
    atomic_write(paths["json"], json.dumps(summary, indent=2))
    return paths
