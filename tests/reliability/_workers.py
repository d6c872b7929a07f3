"""A job function for the worker-death test: it records its pid, then blocks until killed."""

from __future__ import annotations

import os
import threading
from pathlib import Path
from typing import Any


def block(job: Any) -> dict[str, Any]:
    folder = Path(os.environ["RELIABILITY_PIDS"])
    (folder / f"worker-{os.getpid()}").write_text(str(job))
    threading.Event().wait()  # forever: only a kill ends it
    return {}
