"""Offline replay: run detector configurations over recorded episodes and say when each fires.

Replay is *detection only*. For every configuration a fresh detector
(:func:`~progress_monitor.build_detector`) reads the recorded answers in order:

- answers recorded under a rewind instruction are skipped (they answer another prompt), and the
  detector is reset when a recorded rewind ends, as the recording monitor cleared its history;
- answer text is parsed with the configuration's ``parse`` mode; without text the recorded plan
  is used; an unreadable answer is a query without a reading (the detector's ``on_missing``);
- after a firing the detector is reset and replay goes on. The first firing is exact; later ones
  are indicative only, because the real run would have diverged once a rewind started.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, replace

from progress_monitor._actions import ActionDecoder
from progress_monitor._config import MonitorConfig
from progress_monitor._monitor import build_detector
from progress_monitor._parser import parse_for_monitor
from progress_monitor._plan import OBSERVED_FIELDS, Plan, Point
from progress_monitor.detectors import Detector
from progress_monitor.offline._logs import Episode, QueryRecord, recorded_rewinds

__all__ = ["EpisodeReplay", "Firing", "replay", "replay_episode"]

Configs = Mapping[str, MonitorConfig | Detector]


@dataclass(frozen=True, slots=True)
class Firing:
    """One firing of a configuration during replay.

    Attributes:
        index: the position of that query in the episode (0-based), for time to detection.
        query: the recorded index of the query at which it fired.
        env_step: that query's environment step, if recorded.
        detector: the detector that fired.
        reason: its explanation.
    """

    index: int
    query: int
    env_step: int | None
    detector: str
    reason: str


@dataclass(frozen=True, slots=True)
class EpisodeReplay:
    """What every configuration did on one episode.

    Attributes:
        episode_id: the episode's id.
        source: the log file.
        task: the task instruction, if known.
        success: the label (``None``: unlabelled).
        queries: the number of recorded queries.
        counts: the remaining-subtask count read at each query (``None`` where absent or skipped).
        firings: configuration name -> its firings, in order.
        rewinding: per query, whether it was answered under a rewind in the recorded run.
        rewinds: the positions of the queries at which a recorded rewind (or reverse replay) started.
        trajectories: the planned trajectory read at each query (``None`` where absent or skipped).
    """

    episode_id: str
    source: str
    task: str | None
    success: bool | None
    queries: int
    counts: tuple[int | None, ...]
    firings: Mapping[str, tuple[Firing, ...]]
    rewinding: tuple[bool, ...] = ()
    rewinds: tuple[int, ...] = ()
    trajectories: tuple[tuple[Point, ...] | None, ...] = ()

    def first(self, config: str) -> Firing | None:
        """The first firing of ``config``, or ``None`` if it never fired."""
        fired = self.firings[config]
        return fired[0] if fired else None

    @property
    def rescued(self) -> bool:
        """The episode succeeded after a recorded rewind: a firing here is not a plain false alarm."""
        return bool(self.success and self.rewinds)

    def outcome(self, config: str) -> str:
        """What ``config`` did here: ``"detected"`` (fired on a failure), ``"missed"`` (a failure it
        never fired on), ``"false alarm"`` (fired on a success), ``"rescued"`` (fired on a success
        that followed a recorded rewind), ``"quiet"`` (no firing on a success) or ``"unlabelled"``."""
        fired = bool(self.firings[config])
        if self.success is None:
            return "unlabelled"
        if not self.success:
            return "detected" if fired else "missed"
        if not fired:
            return "quiet"
        return "rescued" if self.rescued else "false alarm"


def read_plan(
    record: QueryRecord, *, strict: bool, action_decoder: ActionDecoder | None = None
) -> Plan | None:
    """The plan of one recorded query exactly as a live monitor with ``parse`` = strict/lenient
    reads it (:func:`~progress_monitor.parse_for_monitor`): the action field never decides
    whether the answer is readable. Without answer text, the recorded plan is used. What the
    recorded plan carries that no answer text holds (``count_confidence``, ``gripper_opening``)
    is kept.
    """
    if record.answer is None:
        return record.plan
    plan = parse_for_monitor(record.answer, strict=strict, action_decoder=action_decoder)[0]
    if plan is None or record.plan is None:
        return plan
    observed = {name: getattr(record.plan, name) for name in OBSERVED_FIELDS}
    kept = {name: value for name, value in observed.items() if value is not None}
    return replace(plan, **kept) if kept else plan  # the text cannot hold them; the plan does


def _detector(spec: MonitorConfig | Detector, strict: bool) -> tuple[Detector, bool]:
    if isinstance(spec, MonitorConfig):
        return build_detector(spec), spec.parse == "strict"
    if isinstance(spec, Detector):
        spec.reset()
        return spec, strict
    raise TypeError(
        f"a configuration must be a MonitorConfig or a Detector, actual type: {type(spec).__name__}"
    )


def replay_episode(
    episode: Episode,
    configs: Configs,
    *,
    action_decoder: ActionDecoder | None = None,
    first_only: bool = False,
    strict: bool = False,
) -> EpisodeReplay:
    """Replay one episode under every configuration of ``configs`` (name -> config or detector).

    With ``first_only`` each configuration stops at its first firing (all that metrics and
    calibration need). ``strict`` is the parse mode for configurations given as detectors (a
    ``MonitorConfig`` brings its own).

    Example:
        >>> from progress_monitor import MonitorConfig, Plan
        >>> from progress_monitor.offline import Episode, QueryRecord
        >>> qs = tuple(QueryRecord(i, None, None, None, Plan(count=c), None, False)
        ...            for i, c in enumerate([2, 3, 3, 1]))
        >>> ep = Episode("ep0", "-", "rollout", "task", False, None, qs)
        >>> replay_episode(ep, {"paper": MonitorConfig.preset("paper")}).first("paper").query
        2
    """
    plans: dict[bool, list[Plan | None]] = {}

    def plans_for(strict: bool) -> list[Plan | None]:
        if strict not in plans:
            plans[strict] = [
                read_plan(q, strict=strict, action_decoder=action_decoder) for q in episode.queries
            ]
        return plans[strict]

    firings: dict[str, tuple[Firing, ...]] = {}
    for name, spec in configs.items():
        detector, strict_parse = _detector(spec, strict)
        read = plans_for(strict_parse)
        fired: list[Firing] = []
        was_rewinding = False
        for index, (record, plan) in enumerate(zip(episode.queries, read, strict=True)):
            if record.rewinding:
                was_rewinding = True
                continue
            if was_rewinding:
                detector.reset()
                was_rewinding = False
            anomaly = detector.update(record.query, plan)
            if anomaly is not None:
                fired.append(Firing(index, record.query, record.env_step, anomaly.detector, anomaly.reason))
                if first_only:
                    break
                detector.reset()
        firings[name] = tuple(fired)
    read = plans[next(iter(plans))] if plans else []
    shown = [None if record.rewinding else plan for record, plan in zip(episode.queries, read, strict=True)]
    return EpisodeReplay(
        episode.episode_id,
        episode.source,
        episode.task,
        episode.success,
        len(episode.queries),
        tuple(None if plan is None else plan.count for plan in shown),
        firings,
        tuple(record.rewinding for record in episode.queries),
        recorded_rewinds(episode),
        tuple(None if plan is None else plan.trajectory for plan in shown),
    )


def replay(
    episodes: Iterable[Episode], configs: Configs, *, action_decoder: ActionDecoder | None = None
) -> Iterator[EpisodeReplay]:
    """Replay each episode in turn (lazily: one episode in memory at a time)."""
    if not configs:
        raise ValueError("replay needs at least one configuration")
    for episode in episodes:
        yield replay_episode(episode, configs, action_decoder=action_decoder)
