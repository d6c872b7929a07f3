"""The shared hypothesis strategies live in the public :mod:`progress_monitor.testing`; this shim
keeps ``from strategies import ...`` working in our tests."""

from progress_monitor.testing.strategies import (
    FRAGMENTS,
    action_chunks,
    answer_texts,
    descriptions,
    plans,
    points,
)

__all__ = ["FRAGMENTS", "action_chunks", "answer_texts", "descriptions", "plans", "points"]
