"""``check_detector``: a conformance check users run on their own detectors."""

from __future__ import annotations

import copy
from collections.abc import Sequence

from progress_monitor.detectors.base import Anomaly, Detector
from progress_monitor.errors import ProgressMonitorError
from progress_monitor.plan import Plan, Point, Subtask

__all__ = ["DetectorCheckError", "check_detector", "probe_sequences"]


class DetectorCheckError(ProgressMonitorError, AssertionError):
    """A detector broke the :class:`~progress_monitor.detectors.base.Detector` contract."""


def probe_sequences() -> dict[str, tuple[Plan | None, ...]]:
    """Query sequences that exercise a detector: rising and falling counts, a frozen plan,
    a moving plan, gaps (``None``) and plans with fields missing."""
    moving = tuple(
        Plan(count=2, trajectory=(Point(10 + 7 * i, 20), Point(100, 100 + 3 * i))) for i in range(12)
    )
    frozen = Plan(
        count=2,
        subtasks=(Subtask("grasp the cube", Point(60, 70)), Subtask("lift it", Point(60, 20))),
        trajectory=(Point(30, 40), Point(45, 55), Point(60, 70)),
    )
    rising = tuple(Plan(count=c, trajectory=(Point(c, c),)) for c in (1, 1, 2, 2, 3, 3, 3, 4, 4))
    falling = tuple(Plan(count=c) for c in (6, 5, 5, 4, 2, 1, 1, 0))
    gappy: tuple[Plan | None, ...] = (frozen, None, frozen, Plan(), frozen, None, *(frozen,) * 8)
    return {
        "moving": moving,
        "frozen": (frozen,) * 12,
        "rising": rising,
        "falling": falling,
        "gappy": gappy,
    }


def _run(detector: Detector, plans: Sequence[Plan | None], where: str) -> list[Anomaly | None]:
    results: list[Anomaly | None] = []
    for step, plan in enumerate(plans):
        try:
            result = detector.update(step, plan)
        except Exception as err:  # the checker reports any failure of user code
            raise DetectorCheckError(f"{where}: update({step}, ...) raised {err!r}") from err
        if result is not None:
            if not isinstance(result, Anomaly):
                raise DetectorCheckError(
                    f"{where}: update() must return an Anomaly or None, actual value: {result!r}"
                )
            if result.step != step:
                raise DetectorCheckError(
                    f"{where}: the anomaly's step must be the query's step {step}, "
                    f"actual value: {result.step}"
                )
            if not isinstance(result.detector, str) or not result.detector:
                raise DetectorCheckError(f"{where}: the anomaly must name its detector")
        results.append(result)
    return results


def check_detector(detector: Detector, sequences: dict[str, Sequence[Plan | None]] | None = None) -> None:
    """Check that ``detector`` follows the detector contract; raise :class:`DetectorCheckError` if not.

    Checked: the protocol's members exist; ``name`` is a non-empty string; ``update`` accepts every
    probe sequence (including ``None`` plans and plans with absent fields) and returns ``Anomaly``
    or ``None`` with the query's step; replaying a sequence after ``reset()`` gives exactly the
    results of a fresh copy (so ``reset`` clears all state and decisions are deterministic).

    Args:
        detector: the detector to check; it is reset afterwards.
        sequences: named query sequences to replay (default: :func:`probe_sequences`).

    Example:
        >>> from progress_monitor import CountRegression
        >>> check_detector(CountRegression())
    """
    if not isinstance(detector, Detector):
        raise DetectorCheckError(
            f"{detector!r} does not follow the Detector protocol (name, update(step, plan), reset())"
        )
    if not isinstance(detector.name, str) or not detector.name:
        raise DetectorCheckError(f"detector name must be a non-empty string, actual value: {detector.name!r}")
    cases = probe_sequences() if sequences is None else dict(sequences)
    try:
        pristine = copy.deepcopy(detector)
    except Exception as err:  # user objects may refuse to copy
        raise DetectorCheckError(f"the detector must support copy.deepcopy: {err!r}") from err
    detector.reset()
    names = list(cases)
    for i, name in enumerate(names):
        expected = _run(copy.deepcopy(pristine), cases[name], f"sequence {name!r} on a fresh copy")
        # Dirty the detector with another sequence, reset, and replay: results must match.
        _run(detector, cases[names[(i + 1) % len(names)]], f"warm-up before {name!r}")
        detector.reset()
        got = _run(detector, cases[name], f"sequence {name!r} after reset()")
        if got != expected:
            raise DetectorCheckError(
                f"sequence {name!r}: results after reset() differ from a fresh detector "
                f"(reset must clear all state): {got} != {expected}"
            )
        again = _run(copy.deepcopy(pristine), cases[name], f"sequence {name!r} replayed")
        if again != expected:
            raise DetectorCheckError(f"sequence {name!r}: replay is not deterministic")
        detector.reset()
