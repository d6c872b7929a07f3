"""The end-to-end See-Plan-Rewind demo (the same as ``spr demo``).

One ``lift`` episode with the shipped checkpoint (or the scripted expert when no checkpoint
ships): the cube is dropped just after the grasp, the progress monitor sees the remaining count
rise, rewinds ("return to initial position" for 3 queries) and the policy picks the cube up again.
Writes ``demo_out/demo.rrd`` (open with ``rerun demo_out/demo.rrd``), ``demo_out/demo.gif`` and a
per-query log for ``progress-monitor replay demo_out/demo_log.jsonl``.

Run::

    MUJOCO_GL=egl python examples/demo.py [OUT_DIR]
"""

from __future__ import annotations

import os
import sys

os.environ.setdefault("MUJOCO_GL", "egl")  # before anything imports robosuite

from spr_reference.demo import format_report, run_demo


def main() -> None:
    """Run the demo and print its report."""
    out = sys.argv[1] if len(sys.argv) > 1 else "demo_out"
    print(format_report(run_demo(out)))


if __name__ == "__main__":
    main()
