"""Out-of-distribution conditions: perturbations applied at reset, faults injected mid-episode.

Every condition is a seeded, JSON-serialisable spec. Perturbations act on an env only through
:class:`~spr_reference.sim.perturbable.PerturbationTarget` (the harness implements it; this
package never imports :mod:`spr_reference.sim.env`); faults act through the same target while the
closed loop runs.

Example:
    >>> from spr_reference.conditions import CameraPose, PerturbationSet  # doctest: +SKIP
    >>> env.set_perturbations(PerturbationSet(seed=1, items=[CameraPose()]))  # doctest: +SKIP
"""

from __future__ import annotations

from spr_reference._lazy import lazy_exports

_EXPORTS = {
    "BlockArm": "faults",
    "CameraPose": "perturbations",
    "Distractor": "perturbations",
    "DropObject": "faults",
    "FaultSet": "faults",
    "FaultSpec": "faults",
    "FaultSpecAdapter": "faults",
    "ImageBlur": "perturbations",
    "ImageNoise": "perturbations",
    "KnockObject": "faults",
    "Lighting": "perturbations",
    "ObjectLayout": "perturbations",
    "Paraphrase": "perturbations",
    "PerturbationSet": "perturbations",
    "PerturbationSpec": "perturbations",
    "PushArm": "faults",
    "RobotInitJoints": "perturbations",
    "SurfaceColor": "perturbations",
    "SurfaceTexture": "perturbations",
    "Trigger": "faults",
}

__all__, __getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, globals())
