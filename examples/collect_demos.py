"""Record scripted-expert demonstrations and read them back (what ``spr collect`` does).

Run: ``PYTHONPATH=src python examples/collect_demos.py /tmp/lift_demos.hdf5``
"""

from __future__ import annotations

import sys

from spr_reference.cli import main as spr
from spr_reference.demos import read_demos


def main(argv: list[str]) -> int:
    out = argv[0] if argv else "lift_demos.hdf5"
    code = spr(["collect", "--task", "lift", "--episodes", "5", "--out", out, "--image-size", "64"])
    if code:
        return code
    demos = read_demos(out)
    for demo in demos.demos:
        sys.stdout.write(
            f"{demo.name}: {demo.num_samples} steps, init state {demo.init_state}, "
            f"grip track {demo.obs['grip_pixel'][0].tolist()} -> {demo.obs['grip_pixel'][-1].tolist()}\n"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
