"""The closed loop: a policy, an optional progress monitor and an env, query after query.

:func:`run_episode` executes each action chunk through the core's ``ChunkBroker``, hands every
answer to the monitor, applies its instruction at the next query, and records one
:class:`QueryTrace` per query. Used by ``spr eval``, ``spr collect``, ``spr demo`` and the
benchmarks.

Example:
    >>> from spr_reference.loop import run_episode  # doctest: +SKIP
    >>> run_episode(env, expert, render=False).success  # doctest: +SKIP
    True
"""

from __future__ import annotations

from spr_reference._lazy import lazy_exports

_EXPORTS = {
    "EpisodeResult": "runner",
    "Policy": "runner",
    "QueryTrace": "runner",
    "StepHook": "runner",
    "run_episode": "runner",
}

__all__, __getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, globals())
