"""The scripted SPR expert: a privileged-state waypoint machine that also writes the perfect answer.

:mod:`~spr_reference.expert.scripted` is the phase machine and its action chunks;
:mod:`~spr_reference.expert.placement` the geometry of the plan (where to grasp, carry and
release); :mod:`~spr_reference.expert.answer` what the expert says (subtasks, points and the
trajectory) from a snapshot of the machine; :mod:`~spr_reference.expert.grasp` and
:mod:`~spr_reference.expert.clearance` the pick planning and scene collision geometry;
:mod:`~spr_reference.expert.home` lends its pose controller to any policy's rewind
(:class:`~spr_reference.expert.home.HomeRewind`, ``spr eval``'s ``+home``). It reads the harness
(:mod:`spr_reference.sim`) and the core; nothing else.

Example:
    >>> from spr_reference.expert import ScriptedExpert  # doctest: +SKIP
    >>> expert = ScriptedExpert(env); expert.reset()  # doctest: +SKIP
"""

from __future__ import annotations

from spr_reference._lazy import lazy_exports

_EXPORTS = {
    "ExpertConfig": "config",
    "HomeRewind": "home",
    "Phase": "phases",
    "PolicyOutput": "config",
    "ScriptedExpert": "scripted",
    "describe": "answer",
}

__all__, __getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, globals())
