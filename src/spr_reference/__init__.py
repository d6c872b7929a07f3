"""The reference See-Plan-Rewind system built on :mod:`progress_monitor`.

Subpackages load lazily; ``spr_reference.sim`` needs the ``sim`` extra
(``pip install -e ".[sim]"`` from a clone).
"""

__all__: list[str] = []
