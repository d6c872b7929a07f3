"""The LIBERO scene behind a dataset: its task in the harness, its goals, its agentview camera.

No dataset stores camera matrices: the agentview pose comes from the LIBERO scene class, so the
scene is rebuilt by the harness from the task's BDDL file (:func:`spr_reference.sim.make_env`)
and its camera read once per task (:class:`LiberoScenes`). The task is found from what each
format keeps: the BDDL file name (LIBERO's released HDF5), the file name (the no-noops
regeneration) or the instruction (LeRobot). Needs the ``sim`` extra.

Example:
    >>> libero_task_by_name("pick_up_the_alphabet_soup_and_place_it_in_the_basket")  # doctest: +SKIP
    'libero_object/0'
"""

from __future__ import annotations

import functools
from collections.abc import Iterable
from typing import Any, Final, Protocol, runtime_checkable

from spr_reference.curation.episode import CameraProjection, TaskStructure

__all__ = [
    "LIBERO_SUITES",
    "LiberoScenes",
    "Scenes",
    "libero_task_by_instruction",
    "libero_task_by_name",
    "scene_camera_model",
    "suite_tasks",
    "task_structure_of",
]

LIBERO_SUITES: Final = ("libero_spatial", "libero_object", "libero_goal", "libero_10", "libero_90")
"""The suites searched, in order, when a dataset does not say which one it comes from."""


@functools.cache
def suite_tasks(suite: str) -> tuple[tuple[str, str, str], ...]:
    """``(harness task name, LIBERO task name, instruction)`` of every task of ``suite``.

    Raises:
        spr_reference.sim.UnknownTaskError: the suite is not registered.
    """
    from spr_reference.sim.tasks import UnknownTaskError, get_task

    out = []
    index = 0
    while True:
        try:
            spec = get_task(f"{suite}/{index}")
        except UnknownTaskError:
            if index == 0:
                raise
            break
        name = (spec.bddl_file or "").rsplit("/", 1)[-1].removesuffix(".bddl")
        out.append((spec.name, name, spec.instruction))
        index += 1
    return tuple(out)


def _search(suites: Iterable[str] | None) -> tuple[str, ...]:
    return tuple(LIBERO_SUITES if suites is None else suites)


def libero_task_by_name(name: str, suites: Iterable[str] | None = None) -> str | None:
    """The harness task whose LIBERO task name (its BDDL file's stem) is ``name``, or ``None``."""
    for suite in _search(suites):
        for task, task_name, _ in suite_tasks(suite):
            if task_name == name:
                return task
    return None


def _normalised(text: str) -> str:
    return " ".join(text.lower().replace(".", " ").split())


def libero_task_by_instruction(instruction: str, suites: Iterable[str] | None = None) -> str | None:
    """The first harness task (suites in order) whose instruction is ``instruction`` (case and
    whitespace aside), or ``None``."""
    wanted = _normalised(instruction)
    for suite in _search(suites):
        for task, _, text in suite_tasks(suite):
            if _normalised(text) == wanted:
                return task
    return None


@functools.cache
def task_structure_of(task: str) -> TaskStructure | None:
    """The goals of a harness LIBERO task, from its BDDL file (``None``: not all pick-and-place)."""
    from spr_reference.curation.hdf5 import task_structure_from_settings
    from spr_reference.sim.tasks import get_task

    return task_structure_from_settings({"task": get_task(task).to_dict()})


def scene_camera_model(task: str, camera: str = "agentview") -> Any:
    """The harness :class:`~spr_reference.sim.camera.CameraModel` of ``camera`` in ``task``'s scene,
    read from an env built once per task and process (the camera is fixed in the world)."""
    return _camera_model(task, camera)


@functools.cache
def _camera_model(task: str, camera: str) -> Any:
    from spr_reference.sim.env import EnvConfig, make_env

    env = make_env(task, EnvConfig(camera=camera))
    try:
        env.reset(0, render=False)
        return env.camera_model()
    finally:
        env.close()


@runtime_checkable
class Scenes(Protocol):
    """What the sources need to know about LIBERO scenes (the harness answers; tests fake it)."""

    def task_by_name(self, name: str, suites: Iterable[str] | None = None) -> str | None:
        """The harness task of a LIBERO task name, or ``None``."""
        ...

    def task_by_instruction(self, instruction: str, suites: Iterable[str] | None = None) -> str | None:
        """The harness task of an instruction, or ``None``."""
        ...

    def instruction(self, task: str) -> str:
        """The task's instruction."""
        ...

    def structure(self, task: str) -> TaskStructure | None:
        """The task's goals (``None``: not all pick-and-place)."""
        ...

    def camera(self, task: str, width: int, height: int) -> CameraProjection:
        """The task's agentview camera for a ``width`` x ``height`` image, harness orientation."""
        ...


class LiberoScenes:
    """The installed LIBERO benchmark and the harness: task lookups and each scene's camera.

    The camera of a task is read once from a harness env built for it, then kept
    (:func:`scene_camera_model`).

    Args:
        camera: the camera name in the scene (LIBERO's policy camera is ``agentview``).

    Example:
        >>> scenes = LiberoScenes()  # doctest: +SKIP
        >>> scenes.camera("libero_spatial/0", 256, 256).matrix.shape  # doctest: +SKIP
        (3, 4)
    """

    def __init__(self, camera: str = "agentview") -> None:
        self.camera_name = camera

    def task_by_name(self, name: str, suites: Iterable[str] | None = None) -> str | None:
        """See :func:`libero_task_by_name`."""
        return libero_task_by_name(name, suites)

    def task_by_instruction(self, instruction: str, suites: Iterable[str] | None = None) -> str | None:
        """See :func:`libero_task_by_instruction`."""
        return libero_task_by_instruction(instruction, suites)

    def instruction(self, task: str) -> str:
        """The benchmark's instruction of ``task``."""
        from spr_reference.sim.tasks import get_task

        return get_task(task).instruction

    def structure(self, task: str) -> TaskStructure | None:
        """See :func:`task_structure_of`."""
        return task_structure_of(task)

    def camera_model(self, task: str) -> Any:
        """The harness :class:`~spr_reference.sim.camera.CameraModel` of ``task``'s camera."""
        return scene_camera_model(task, self.camera_name)

    def camera(self, task: str, width: int, height: int) -> CameraProjection:
        """See :class:`Scenes`."""
        return CameraProjection.from_camera_model(self.camera_model(task), width, height)
