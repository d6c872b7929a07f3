"""``check_detector``: a conformance check users run on their own detectors."""

from __future__ import annotations

import copy
import json
from collections.abc import Sequence
from typing import Any

from progress_monitor._errors import ProgressMonitorError
from progress_monitor._plan import Plan, Point, Subtask
from progress_monitor.detectors._base import Anomaly, Detector

__all__ = ["DetectorCheckError", "check_detector", "probe_sequences"]


class DetectorCheckError(ProgressMonitorError, AssertionError):
    """A detector broke the :class:`~progress_monitor.detectors.Detector` contract."""


def probe_sequences() -> dict[str, tuple[Plan | None, ...]]:
    """Query sequences that exercise a detector: rising and falling counts, a frozen plan,
    a moving plan, gaps (``None``), plans with fields missing, a count stuck for 40 queries, a
    falling count confidence and a gripper that grasps, misses and stays closed on nothing."""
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
    stuck = tuple(Plan(count=1, trajectory=(Point(5 * (i % 40), 9),)) for i in range(40))
    confidences = (0.9, 0.8, 0.4, 0.3, 0.2, None, 0.1, 0.6, 0.1, 0.05, 0.02)
    unsure = tuple(Plan(count=2 - (i > 6), count_confidence=p) for i, p in enumerate(confidences))
    openings = (0.08, 0.08, 0.05, 0.04, 0.04, 0.002, None, 0.002, 0.08, 0.001, 0.002, 0.002, 0.003)
    grasping = tuple(Plan(count=2 - (i > 3), gripper_opening=w) for i, w in enumerate(openings))
    return {
        "moving": moving,
        "frozen": (frozen,) * 12,
        "rising": rising,
        "falling": falling,
        "gappy": gappy,
        "stuck": stuck,
        "unsure": unsure,
        "grasping": grasping,
    }


def _run(
    detector: Detector, plans: Sequence[Plan | None], where: str, start: int = 0
) -> list[Anomaly | None]:
    results: list[Anomaly | None] = []
    for step, plan in enumerate(plans, start):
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

    The optional members the monitor and the combinators use are checked when present:

    - ``enabled`` is a bool; with ``enabled = False`` the detector never fires and records
      nothing (enabled again, it decides as a fresh copy);
    - ``state_dict()`` and ``load_state_dict(state)`` come together; the state survives JSON,
      and a fresh copy loaded with the state saved halfway through a sequence decides the rest
      exactly as the detector that saved it.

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
        if hasattr(pristine, "enabled"):
            _check_enabled(pristine, name, cases[name], cases[names[(i + 1) % len(names)]], expected)
        if hasattr(pristine, "state_dict") or hasattr(pristine, "load_state_dict"):
            _check_state(pristine, name, cases[name], expected)


def _check_enabled(
    pristine: Any, name: str, plans: Sequence[Plan | None], other: Sequence[Plan | None], expected: list[Any]
) -> None:
    if not isinstance(pristine.enabled, bool):
        raise DetectorCheckError(f"enabled must be a bool, actual value: {pristine.enabled!r}")
    if not pristine.enabled:
        return
    off = copy.deepcopy(pristine)
    try:
        off.enabled = False
    except AttributeError as err:
        raise DetectorCheckError(f"enabled must be assignable: {err!r}") from err
    fired = [a for a in _run(off, other, f"sequence {name!r} disabled") if a is not None]
    if fired:
        raise DetectorCheckError(f"a disabled detector must never fire, but it returned {fired[0]!r}")
    off.enabled = True
    if _run(off, plans, f"sequence {name!r} enabled again") != expected:
        raise DetectorCheckError(
            f"sequence {name!r}: a disabled detector must record nothing, but enabled again it "
            "decides differently from a fresh copy"
        )


def _check_state(pristine: Any, name: str, plans: Sequence[Plan | None], expected: list[Any]) -> None:
    save, load = getattr(pristine, "state_dict", None), getattr(pristine, "load_state_dict", None)
    if not (callable(save) and callable(load)):
        raise DetectorCheckError("state_dict() and load_state_dict(state) must both be defined, or neither")
    cut = len(plans) // 2
    first = copy.deepcopy(pristine)
    _run(first, plans[:cut], f"sequence {name!r} before saving")
    try:
        state = json.loads(json.dumps(first.state_dict()))
    except (TypeError, ValueError) as err:
        raise DetectorCheckError(f"sequence {name!r}: state_dict() must return JSON data: {err!r}") from err
    second = copy.deepcopy(pristine)
    try:
        second.load_state_dict(state)
    except Exception as err:  # the checker reports any failure of user code
        raise DetectorCheckError(f"sequence {name!r}: load_state_dict() raised {err!r}") from err
    rest = _run(second, plans[cut:], f"sequence {name!r} after load_state_dict()", start=cut)
    if rest != expected[cut:]:
        raise DetectorCheckError(
            f"sequence {name!r}: after a state round trip at query {cut} the decisions differ: "
            f"{rest} != {expected[cut:]}"
        )
