"""Settings for the whole suite: no test may depend on how fast the machine runs it.

Hypothesis by default fails an example that takes over 200 ms (``deadline``) and a strategy that
generates data slowly (the ``too_slow`` health check): both depend on machine load, so both are
off for every property test here. Each test's own ``@settings`` still chooses its example count.
"""

from __future__ import annotations

from hypothesis import HealthCheck, settings

settings.register_profile("no-timing", deadline=None, suppress_health_check=[HealthCheck.too_slow])
settings.load_profile("no-timing")
