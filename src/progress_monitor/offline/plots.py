"""Deprecated path: the code moved to :mod:`progress_monitor.offline._plots`.

Import its public names from :mod:`progress_monitor.offline`.
"""

from progress_monitor._deprecated import alias_module

__getattr__, __dir__ = alias_module(__name__, "progress_monitor.offline._plots")
