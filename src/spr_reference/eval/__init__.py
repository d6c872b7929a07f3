"""Closed-loop evaluation of SPR policies: every (task, suite, policy) combination, in parallel.

Names load lazily (``import spr_reference.eval`` imports nothing heavy)::

    from spr_reference.eval import EvalConfig, evaluate
    evaluate(EvalConfig(tasks=["lift"], suites=["nominal", "drop"], policies=["spr", "no-rewind"],
                        episodes=10, out="results"))

or ``spr eval --tasks lift --suite nominal,drop --policies spr,no-rewind --episodes 10 --out results``.
See ``docs/results.md`` for the definitions and the figures.
"""

from __future__ import annotations

from spr_reference._lazy import lazy_exports

_HOME = {
    "EpisodeJob": "episode",
    "EvalConfig": "run",
    "PolicySpec": "policies",
    "PolicyUnavailableError": "policies",
    "ResumeMismatchError": "resume",
    "SUITES": "suites",
    "evaluate": "run",
    "load_records": "run",
    "plan_jobs": "run",
    "resolve_policy": "policies",
    "run_job": "episode",
    "run_jobs": "backends",
    "suite_setup": "suites",
    "wilson_interval": "stats",
    "write_report": "report",
}

__all__, __getattr__, __dir__ = lazy_exports(__name__, _HOME, globals())
