"""A tiny progress printer for long offline runs (no tqdm in the core)."""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import TextIO

__all__ = ["Progress"]


class Progress:
    """Counts items and reports them on a stream (stderr by default).

    On a terminal the count is redrawn in place, at most every ``interval`` seconds, and the final
    line stays. Elsewhere (a pipe, a file, a CI log) only the final line is written, by
    :meth:`close`: what a non-interactive run prints never depends on how fast it ran.

    Args:
        label: what is counted, e.g. ``"replay"``.
        stream: where to report (default ``sys.stderr``).
        interval: the least number of seconds between redraws on a terminal.
        enabled: ``False`` reports nothing.
        clock: the time source, in seconds (default :func:`time.monotonic`).

    Example:
        >>> import io
        >>> out = io.StringIO()
        >>> p = Progress("replay", stream=out)
        >>> for _ in range(3):
        ...     p.update()
        >>> p.close(); out.getvalue().split(" in ")[0]
        'replay: 3 episodes'
    """

    def __init__(
        self,
        label: str,
        *,
        stream: TextIO | None = None,
        interval: float = 0.5,
        enabled: bool = True,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.label = label
        self.stream = sys.stderr if stream is None else stream
        self.interval = interval
        self.enabled = enabled
        self.count = 0
        self._clock = clock
        self._start = self._last = clock()
        self._tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self._drawn = False

    def _line(self) -> str:
        elapsed = self._clock() - self._start
        return f"{self.label}: {self.count} episodes in {elapsed:.1f} s"

    def update(self, n: int = 1) -> None:
        """Count ``n`` more items; on a terminal, redraw if ``interval`` has passed."""
        self.count += n
        if not (self.enabled and self._tty):
            return
        now = self._clock()
        if now - self._last >= self.interval:
            self._last = now
            self.stream.write("\r" + self._line())
            self.stream.flush()
            self._drawn = True

    def close(self) -> None:
        """Write the final count (one line)."""
        if self.enabled:
            self.stream.write(("\r" if self._drawn else "") + self._line() + "\n")
            self.stream.flush()
