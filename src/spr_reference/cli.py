"""The ``spr`` command line: ``collect``, ``curate``, ``train``, ``eval`` and ``demo``.

Each subcommand lives in its own module and registers its parser here
(:mod:`spr_reference.collect`, :mod:`spr_reference.curation.cli`, :mod:`spr_reference.model.cli`,
:mod:`spr_reference.eval.cli`, :mod:`spr_reference.demo`); this module only dispatches and turns a
missing optional dependency into one line naming the extra to install.
"""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Sequence
from typing import Final

from progress_monitor import install_hint

__all__ = ["main"]

_log = logging.getLogger("spr")


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="spr", description="See-Plan-Rewind reference tools.")
    commands = parser.add_subparsers(dest="command", required=True)
    from spr_reference.collect import add_collect_parser  # spr collect (the sim loads only when it runs)

    add_collect_parser(commands)
    from spr_reference.curation.cli import add_curate_parser  # spr curate (numpy-only import)

    add_curate_parser(commands)
    from spr_reference.model.cli import add_train_parser  # spr train (torch loads only when it runs)

    add_train_parser(commands)
    from spr_reference.eval.cli import add_eval_parser  # spr eval (the sim loads only when it runs)

    add_eval_parser(commands)
    from spr_reference.demo import add_demo_parser  # spr demo

    add_demo_parser(commands)
    return parser


# The extra that brings each third-party package the subcommands import (pyproject.toml).
_EXTRA_OF: Final = {
    **dict.fromkeys(("numpy", "scipy", "h5py", "mujoco", "robosuite", "libero", "tqdm"), "sim"),
    **dict.fromkeys(("torch", "safetensors"), "model"),
    **dict.fromkeys(("rerun", "imageio", "imageio_ffmpeg", "PIL"), "viz"),
    "ray": "ray",
}


def _missing_extra(err: ModuleNotFoundError) -> str | None:
    """The one-line message for a missing optional dependency, or ``None`` if it is not one."""
    extra = _EXTRA_OF.get((err.name or "").split(".")[0])
    if extra is None:
        return None
    first = "pip install torch==2.13.0 first (CPU build), then " if extra == "model" else ""
    return f"spr: error: {err}: spr needs the {extra!r} extra: {first}{install_hint(extra)}"


def _report_missing(err: ModuleNotFoundError) -> int:
    message = _missing_extra(err)
    if message is None:
        raise err
    print(message, file=sys.stderr)
    return 2


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``spr`` console script.

    A missing optional dependency (on a core-only install, no numpy: every subcommand, ``--help``
    included) gives one line naming the extra to install, and exit status 2.
    """
    try:
        parser = _parser()
    except ModuleNotFoundError as err:
        return _report_missing(err)
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(name)s: %(message)s")
    _log.setLevel(logging.INFO)
    if getattr(args, "episodes", 1) < 1:
        _log.error("--episodes must be >= 1, actual value: %s", args.episodes)
        return 2
    from spr_reference.sim.tasks import UnknownTaskError

    try:
        return int(args.handler(args))
    except UnknownTaskError as err:
        _log.error("%s", err)
        return 2
    except ModuleNotFoundError as err:
        return _report_missing(err)


if __name__ == "__main__":
    sys.exit(main())
