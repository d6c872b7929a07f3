"""The README's commands are valid: every ``spr`` and ``progress-monitor`` command it shows parses.

(That they also chain, collect -> curate -> train -> eval, is ``tests/curation/test_readme_pipeline.py``.)
"""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"


def _commands() -> list[str]:
    """``spr ...`` and ``progress-monitor ...`` commands of the README's bash blocks and code spans."""
    text = README.read_text(encoding="utf-8")
    found = []
    for block in re.findall(r"```bash\n(.*?)```", text, flags=re.S):
        joined = re.sub(r"\\\n\s*", " ", block)
        for line in joined.splitlines():
            for part in line.split("#")[0].split("&&"):
                words = shlex.split(part)
                while words and re.fullmatch(r"[A-Z_]+=\S*", words[0]):  # MUJOCO_GL=egl ...
                    words.pop(0)
                if words and Path(words[0]).name in ("spr", "progress-monitor"):
                    found.append(" ".join([Path(words[0]).name, *words[1:]]))
    spans = re.findall(r"`((?:spr|progress-monitor) [^`]*)`", text)
    return found + [s for s in spans if len(s.split()) > 2]  # not a bare name: `spr collect`


def test_the_readme_shows_the_pipeline_and_the_offline_tools():
    commands = [c.split()[:2] for c in _commands()]
    for sub in ("collect", "curate", "train", "eval", "demo"):  # each as a full command line
        assert ["spr", sub] in commands
    assert ["progress-monitor", "replay"] in commands and ["progress-monitor", "calibrate"] in commands


@pytest.mark.parametrize("command", _commands())
def test_every_readme_command_parses(command):
    pytest.importorskip("numpy")  # the spr parser loads the curation options
    from progress_monitor.cli import _parser as monitor_parser
    from spr_reference.cli import _parser as spr_parser

    program, *argv = shlex.split(command)
    parser = spr_parser() if program == "spr" else monitor_parser()
    try:
        parser.parse_args(argv)
    except SystemExit as exit_:
        pytest.fail(f"README command does not parse (exit {exit_.code}): {command}")
