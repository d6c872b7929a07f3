"""The shared hypothesis strategies live in the public :mod:`progress_monitor.testing`; this shim
keeps ``from strategies import ...`` working in our tests."""

from progress_monitor.testing._strategies import (
    FRAGMENTS,
    WHITESPACE,
    action_chunks,
    answer_texts,
    descriptions,
    plans,
    points,
    whitespace_runs,
)

__all__ = [
    "FRAGMENTS",
    "WHITESPACE",
    "action_chunks",
    "answer_texts",
    "descriptions",
    "plans",
    "points",
    "whitespace_runs",
]
