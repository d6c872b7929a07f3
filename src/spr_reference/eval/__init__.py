"""Closed-loop evaluation of SPR policies: every (task, suite, policy) combination, in parallel.

Names load lazily (``import spr_reference.eval`` imports nothing heavy)::

    from spr_reference.eval import EvalConfig, evaluate
    evaluate(EvalConfig(tasks=["lift"], suites=["nominal", "drop"], policies=["spr", "no-rewind"],
                        episodes=10, out="results"))

or ``spr eval --tasks lift --suite nominal,drop --policies spr,no-rewind --episodes 10 --out results``.
See ``docs/results.md`` for the definitions and the figures.
"""

from __future__ import annotations

import importlib
from typing import Any

_HOME = {
    "EpisodeJob": "episode",
    "EvalConfig": "run",
    "PolicySpec": "policies",
    "PolicyUnavailableError": "policies",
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

__all__ = sorted(_HOME)


def __getattr__(name: str) -> Any:
    module = _HOME.get(name)
    if module is None:
        raise AttributeError(f"module 'spr_reference.eval' has no attribute {name!r}")
    return getattr(importlib.import_module(f"spr_reference.eval.{module}"), name)


def __dir__() -> list[str]:
    return __all__
