"""The "no-noops" regeneration of LIBERO (OpenVLA's ``regenerate_libero_dataset.py``), as used by
OpenVLA, openpi, MolmoAct and SPR.

Same keys as LIBERO's released files, but:

- images at 256 px, still upside down (OpenGL; the 180-degree turn happens later, in the RLDS
  conversion);
- ``obs[k]`` is recorded *before* ``actions[k]`` (the script appends, then steps): frame ``k``
  pairs with action ``k`` directly;
- no-op steps are gone, failed replays too, so the ``demo_<i>`` numbers have gaps (``i`` is the
  original demo's number);
- no attributes at all: the task comes from the file name, ``<task name>_demo.hdf5`` in a folder
  ``<suite>_no_noops``, and the instruction and goals from the installed benchmark's task.

Example:
    >>> source = NoNoopsSource("libero_spatial_no_noops/")  # doctest: +SKIP
    >>> [ref.demo_id for ref in source.demos()][:2]  # doctest: +SKIP
    ['pick_up_..._demo/demo_0', 'pick_up_..._demo/demo_2']
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any, Final

from spr_reference.curation.sources.base import SourceError
from spr_reference.curation.sources.libero_hdf5 import FileInfo, Hdf5DemoSource
from spr_reference.curation.sources.scene import LIBERO_SUITES

__all__ = ["NoNoopsSource", "task_name_from_file"]

_SCENE_PREFIX: Final = re.compile(r"^[A-Z0-9_]*SCENE\d+_")


def task_name_from_file(file: Path) -> tuple[str, str | None]:
    """``(LIBERO task name, suite or None)`` from ``<suite>_no_noops/<task name>_demo.hdf5``.

    Example:
        >>> task_name_from_file(Path("libero_10_no_noops/KITCHEN_SCENE3_turn_on_the_stove_demo.hdf5"))
        ('KITCHEN_SCENE3_turn_on_the_stove', 'libero_10')
    """
    name = file.stem.removesuffix("_demo")
    folder = file.parent.name.removesuffix("_no_noops")
    return name, folder if folder in LIBERO_SUITES else None


class NoNoopsSource(Hdf5DemoSource):
    """A no-noops regenerated LIBERO folder or file (see the module docstring).

    Example:
        >>> NoNoopsSource.obs_after
        False
    """

    kind = "no-noops"
    obs_after = False

    def file_info(self, file: Path, data: Any) -> FileInfo:
        """Task, instruction and goals from the file name and the installed benchmark."""
        name, suite = task_name_from_file(file)
        task = self.scenes.task_by_name(name, (suite,) if suite else self.suites)
        if task is None:
            # The instruction is still in the name (after a LIBERO-10/90 scene prefix).
            instruction = _SCENE_PREFIX.sub("", name).replace("_", " ")
            if not instruction.strip():
                raise SourceError(str(file), f"cannot read a task from the file name {file.name!r}")
            return FileInfo(instruction, None, suite, None, "opengl")
        return FileInfo(
            self.scenes.instruction(task), task, task.split("/")[0], self.scenes.structure(task), "opengl"
        )
