"""The demonstration file format: one HDF5 layout, its bounded reader and its atomic writer.

:mod:`~spr_reference.demos.format` defines the layout and reads it (every shape, dtype and value
checked, work bounded by :mod:`~spr_reference.demos.hdf5_checks`);
:mod:`~spr_reference.demos.recording` records episodes of the closed loop into it. Curation
reads demos through :func:`read_demos` (its ``curation/hdf5.py`` only maps a :class:`Demo` onto
its own episode type).

Example:
    >>> from spr_reference.demos import read_demos  # doctest: +SKIP
    >>> demos = read_demos("demos.hdf5")  # doctest: +SKIP
"""

from __future__ import annotations

from spr_reference._lazy import lazy_exports

_EXPORTS = {
    "Demo": "format",
    "DemoFile": "format",
    "DemoFileError": "format",
    "DemoRecorder": "recording",
    "DemoWriter": "recording",
    "read_demos": "format",
}

__all__, __getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, globals())
