"""A tiny progress printer for long offline runs (no tqdm in the core)."""

from __future__ import annotations

import sys
import time
from typing import TextIO

__all__ = ["Progress"]


class Progress:
    """Counts items and reports on a stream (stderr by default), at most every ``interval`` seconds.

    On a terminal the line is redrawn in place; elsewhere (CI logs) a line is printed at each report.

    Args:
        label: what is counted, e.g. ``"replay"``.
        stream: where to report (default ``sys.stderr``).
        interval: the least number of seconds between reports.
        enabled: ``False`` reports nothing.

    Example:
        >>> import io
        >>> out = io.StringIO()
        >>> p = Progress("replay", stream=out, interval=3600)
        >>> for _ in range(3):
        ...     p.update()
        >>> p.close(); out.getvalue().split(" in ")[0]
        'replay: 3 episodes'
    """

    def __init__(
        self, label: str, *, stream: TextIO | None = None, interval: float = 0.5, enabled: bool = True
    ) -> None:
        self.label = label
        self.stream = sys.stderr if stream is None else stream
        self.interval = interval
        self.enabled = enabled
        self.count = 0
        self._start = self._last = time.monotonic()
        self._tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self._drawn = False
        self._reported = -1

    def _line(self) -> str:
        elapsed = time.monotonic() - self._start
        return f"{self.label}: {self.count} episodes in {elapsed:.1f} s"

    def update(self, n: int = 1) -> None:
        """Count ``n`` more items; report if ``interval`` has passed."""
        self.count += n
        now = time.monotonic()
        if self.enabled and now - self._last >= self.interval:
            self._last = now
            self.stream.write(("\r" + self._line()) if self._tty else self._line() + "\n")
            self.stream.flush()
            self._drawn = self._tty
            self._reported = self.count

    def close(self) -> None:
        """Print the final count."""
        if self.enabled and (self._tty or self._reported != self.count):
            self.stream.write(("\r" if self._drawn else "") + self._line() + "\n")
            self.stream.flush()
