"""Write the evaluation report: success table (Markdown, CSV, JSON), drops, rewind stats, the plot."""

from __future__ import annotations

import csv
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from spr_reference.eval.stats import rewind_stats, success_curve, success_table, suite_drops

__all__ = ["write_report"]


def _pct(value: float | None) -> str:
    return "-" if value is None else f"{100 * value:.1f}"


def _markdown(rows: list[dict[str, Any]], drops: list[dict[str, Any]], rewinds: list[dict[str, Any]]) -> str:
    lines = [
        "# Evaluation results",
        "",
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
    return "\n".join(lines) + "\n"


def _plot(records: Sequence[dict[str, Any]], path: Path) -> list[int]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    top = max((r["max_steps"] for r in records if r.get("status") == "ok"), default=0)
    limits = sorted({max(1, round(top * f / 20)) for f in range(1, 21)}) if top else []
    curves = success_curve(records, limits)
    fig, ax = plt.subplots(figsize=(6, 4), dpi=120)
    for policy, values in curves.items():
        ax.plot(limits, [100 * v for v in values], marker="o", markersize=3, label=policy)
    ax.set_xlabel("maximum episode length (control steps)")
    ax.set_ylabel("success rate (%)")
    ax.set_ylim(-2, 102)
    ax.grid(alpha=0.3)
    ax.legend()
    ax.set_title("Success vs maximum episode length")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return limits


def write_report(
    records: Sequence[dict[str, Any]], out: str | Path, *, command: str | None = None
) -> dict[str, Path]:
    """Write ``results.md``, ``results.csv``, ``results.json`` and ``success_vs_length.png`` into ``out``.

    Args:
        records: episode records (``episodes.jsonl``), crashed ones included.
        out: the output folder.
        command: the command line, stored in the JSON and the Markdown.

    Returns:
        The paths written, by kind.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rows = success_table(records)
    drops = suite_drops(rows)
    rewinds = rewind_stats(records)
    paths = {
        "markdown": out / "results.md",
        "csv": out / "results.csv",
        "json": out / "results.json",
        "plot": out / "success_vs_length.png",
    }
    text = _markdown(rows, drops, rewinds)
    if command:
        text = text.replace("# Evaluation results\n", f"# Evaluation results\n\nCommand: `{command}`\n", 1)
    crashed = [r for r in records if r.get("status") != "ok"]
    if crashed:
        text += "\n## Crashed episodes\n\n" + "\n".join(
            f"- `{r['job_id']}`: {r.get('error')}" for r in crashed
        )
        text += "\n"
    paths["markdown"].write_text(text, encoding="utf-8")
    with open(paths["csv"], "w", newline="", encoding="utf-8") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]) if rows else ["task"])
        writer.writeheader()
        writer.writerows(rows)
    limits = _plot(records, paths["plot"]) if any(r.get("status") == "ok" for r in records) else []
    summary = {
        "command": command,
        "success": rows,
        "drops": drops,
        "rewinds": rewinds,
        "success_vs_length": {"limits": limits, "rates": success_curve(records, limits)},
        "crashed": [{"job_id": r["job_id"], "error": r.get("error")} for r in crashed],
    }
    paths["json"].write_text(json.dumps(summary, indent=2), encoding="utf-8")
    return paths
