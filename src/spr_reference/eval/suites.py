"""Evaluation suites: a ``--suite`` name -> what changes in each episode, and task-name expansion.

Our perturbation suites (after LIBERO-Plus' dimensions) map to the harness's seeded specs:

=================  ============================================================================
suite              harness specs (``spr_reference.conditions.perturbations`` / ``faults``)
=================  ============================================================================
``nominal``        nothing
``camera``         ``CameraPose(max_yaw_deg=10, max_pitch_deg=5, distance_scale=(0.95, 1.05))``
``robot-init``     ``RobotInitJoints(norm=0.1)``
``light``          ``Lighting()`` (harness defaults)
``background``     ``SurfaceColor()``
``layout``         ``ObjectLayout(shift=0.03)``
``distractor``     ``Distractor()``: one extra box (seeded colour, size, yaw) at a free spot in view
``texture``        ``SurfaceTexture()``: table and floor textures swapped for procedural ones
``language``       ``Paraphrase()``
``noise``          ``ImageNoise(sigma=8)``
``blur``           ``ImageBlur(sigma=1)``
``faults``         one fault per episode, cycling by episode index: the named faults ``drop``
                   (``DropObject`` 3 steps after the grasp, 25 steps), ``knock``
                   (``KnockObject(0.05)`` at step 10), ``push`` (``PushArm`` at step 20),
                   ``block`` (``BlockArm(30)`` at step 16)
``drop``           the named fault ``drop`` only (as in ``faults``)
=================  ============================================================================

The named faults are :mod:`spr_reference.conditions.fault_kinds`' table, which ``spr collect
--faults`` shares.

LIBERO-PRO suites are tasks of their own: ``libero-pro:<kind>`` (``lan``, ``object``, ``swap``,
``task``, ``with_mug``...) replaces a LIBERO task ``<suite>/<i>`` by ``<suite>_<kind>/<i>``; it does
not apply to ``lift``/``stack`` (those cells are reported as not applicable). The renamed task is
still served by the model of the task it replaces (``SuiteSetup.model_task``: the LIBERO-Object
model plays ``libero_object_lan/3``).

Example:
    >>> suite_setup("camera", "lift", episode=0, seed=7).perturbations.items[0].kind
    'camera_pose'
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Final

__all__ = ["SUITES", "SuiteNotApplicable", "SuiteSetup", "expand_tasks", "suite_setup", "validate_suite"]

PRO_PREFIX: Final = "libero-pro:"


class SuiteNotApplicable(ValueError):
    """A suite that does not apply to a task (a LIBERO-PRO suite on a robosuite task)."""


@dataclass(frozen=True)
class SuiteSetup:
    """What one episode of a suite runs: the task (maybe a LIBERO-PRO variant), perturbations, faults.

    Attributes:
        task: the task the simulator runs.
        perturbations: a ``PerturbationSet`` or ``None``.
        faults: the fault specs.
        model_task: the task whose checkpoint serves the episode: the task asked for, before a
            suite renamed it (``libero_object/3`` for ``libero_object_lan/3``).
    """

    task: str
    perturbations: Any  # PerturbationSet | None
    faults: tuple[Any, ...]
    model_task: str = ""

    def __post_init__(self) -> None:
        if not self.model_task:
            object.__setattr__(self, "model_task", self.task)


def _perturb(factory: Callable[[], Any]) -> Callable[[int, int], tuple[Any, tuple[Any, ...]]]:
    def make(episode: int, seed: int) -> tuple[Any, tuple[Any, ...]]:
        from spr_reference.conditions import PerturbationSet

        return PerturbationSet(seed=seed, items=[factory()]), ()

    return make


def _faults(kinds: tuple[str, ...]) -> Callable[[int, int], tuple[Any, tuple[Any, ...]]]:
    def make(episode: int, seed: int) -> tuple[Any, tuple[Any, ...]]:
        from spr_reference.conditions.fault_kinds import named_fault

        return None, (named_fault(kinds[episode % len(kinds)]),)

    return make


def _sim_specs() -> dict[str, Callable[[int, int], tuple[Any, tuple[Any, ...]]]]:
    from spr_reference.conditions.perturbations import (
        CameraPose,
        Distractor,
        ImageBlur,
        ImageNoise,
        Lighting,
        ObjectLayout,
        Paraphrase,
        RobotInitJoints,
        SurfaceColor,
        SurfaceTexture,
    )

    return {
        "camera": _perturb(lambda: CameraPose(max_yaw_deg=10, max_pitch_deg=5, distance_scale=(0.95, 1.05))),
        "robot-init": _perturb(lambda: RobotInitJoints(norm=0.1)),
        "light": _perturb(Lighting),
        "background": _perturb(SurfaceColor),
        "layout": _perturb(lambda: ObjectLayout(shift=0.03)),
        "distractor": _perturb(Distractor),
        "texture": _perturb(SurfaceTexture),
        "language": _perturb(Paraphrase),
        "noise": _perturb(lambda: ImageNoise(sigma=8)),
        "blur": _perturb(lambda: ImageBlur(sigma=1)),
        "faults": _faults(("drop", "knock", "push", "block")),
        "drop": _faults(("drop",)),
    }


SUITES: Final = (
    "nominal",
    "camera",
    "robot-init",
    "light",
    "background",
    "layout",
    "distractor",
    "texture",
    "language",
    "noise",
    "blur",
    "faults",
    "drop",
)
"""Our suite names (plus ``libero-pro:<kind>``)."""


def validate_suite(name: str) -> None:
    """Raise ``ValueError`` listing the valid names when ``name`` is not a suite."""
    if name in SUITES or (name.startswith(PRO_PREFIX) and len(name) > len(PRO_PREFIX)):
        return
    raise ValueError(f"unknown suite {name!r}; valid suites: {', '.join(SUITES)}, {PRO_PREFIX}<kind>")


def suite_setup(suite: str, task: str, *, episode: int, seed: int) -> SuiteSetup:
    """The setup of episode ``episode`` of ``suite`` on ``task``, seeded by ``seed``.

    Raises:
        ValueError: unknown suite.
        SuiteNotApplicable: a LIBERO-PRO suite on a task that is not ``<suite>/<index>``.
    """
    validate_suite(suite)
    if suite == "nominal":
        return SuiteSetup(task, None, ())
    if suite.startswith(PRO_PREFIX):
        kind = suite[len(PRO_PREFIX) :]
        base, sep, index = task.partition("/")
        if not sep:
            raise SuiteNotApplicable(f"suite {suite!r} applies to LIBERO tasks only, not to {task!r}")
        return SuiteSetup(f"{base}_{kind}/{index}", None, (), model_task=task)
    perturbations, faults = _sim_specs()[suite](episode, seed)
    return SuiteSetup(task, perturbations, faults)


def expand_tasks(names: str | list[str]) -> list[str]:
    """Expand task names: a LIBERO suite name (``libero_object``) means all its tasks.

    Args:
        names: comma-separated string or list (``"lift,stack,libero_object"``).

    Raises:
        spr_reference.sim.UnknownTaskError: an unknown task or suite (the message lists valid names).
    """
    from spr_reference.sim import get_task
    from spr_reference.sim.tasks import libero_suites

    items = [n.strip() for n in (names.split(",") if isinstance(names, str) else names) if n.strip()]
    out: list[str] = []
    for name in items:
        if name in ("lift", "stack") or "/" in name:
            get_task(name)
            out.append(name)
            continue
        if name not in libero_suites():
            from spr_reference.sim.tasks import UnknownTaskError, unknown_task_message

            raise UnknownTaskError(unknown_task_message(name, libero_suites()))
        index = 0
        while True:
            try:
                get_task(f"{name}/{index}")
            except KeyError:
                break
            out.append(f"{name}/{index}")
            index += 1
        if index == 0:
            get_task(f"{name}/0")
    return out
