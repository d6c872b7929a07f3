"""The scenarios ``spr demo`` runs: task, initial state, seed, injected fault, monitor config.

Each scenario was chosen (searched over a few candidates) to show a rewind that helps; the demo's
report says so. ``spr demo`` runs ``lift`` by default; ``--task`` picks another:

===================  ==========================================================================
task                 scenario
===================  ==========================================================================
``lift``             the shipped ``lift`` checkpoint, initial state 0, the cube dropped 3 steps
                     after the grasp (:data:`CHECKPOINT_DEMO`)
``libero_object/1``  the shipped LIBERO-Object checkpoint, held-out initial state 42, the arm pushed
                     at step 20 so that the gripper closes on nothing; the ``empty_grasp`` detector
                     fires and the rewind is driven home (``+home``), as episode 42 of ``spr eval
                     --suite faults --policies spr+cal_app_h8g+home`` (:data:`LIBERO_OBJECT_PUSH_DEMO`)
``libero_object/2``  the shipped LIBERO-Object checkpoint, held-out initial state 41, the salad
                     dressing dropped 3 steps after the grasp, as episode 41 of ``spr eval --suite
                     drop`` (:data:`LIBERO_OBJECT_DEMO`)
``libero_object/N``  any other LIBERO-Object task: the same drop on initial state 41 with the
                     evaluation's seed, *not* a chosen scenario (the report says so)
===================  ==========================================================================

Without a checkpoint (or ``--policy expert``) the scripted expert plays :data:`EXPERT_DEMO`
(``stack``), or the asked task's scenario when ``--task`` is given.

Example:
    >>> demo_setup("libero_object/2").init_state, demo_setup("libero_object/2").chosen
    (41, True)
    >>> demo_setup("libero_object/5").chosen
    False
    >>> demo_setup("libero_object/1").fault().kind, demo_setup("libero_object/1").home_rewind
    ('push_arm', True)
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Final

__all__ = [
    "CHECKPOINT_DEMO",
    "DEMOS",
    "EXPERT_DEMO",
    "LIBERO_OBJECT_DEMO",
    "LIBERO_OBJECT_PUSH_DEMO",
    "DemoSetup",
    "choose_policy",
    "demo_checkpoint",
    "demo_setup",
]

_log = logging.getLogger("spr.demo")


@dataclass(frozen=True)
class DemoSetup:
    """One demo scenario: the task, initial state, step limit and the injected fault.

    Attributes:
        task: the task name.
        init_state: the initial-state index.
        max_steps: the step limit.
        trigger: ``"grasped"`` (drop while lifting) or ``"lifted"`` (drop in transport).
        delay: steps after the trigger event before the gripper is forced open.
        duration: steps the gripper is held open.
        (``trigger``, ``delay`` and ``duration`` describe the drop; ``fault_name`` replaces it.)
        story: how the failure reads in the report.
        image_size: the policy camera resolution.
        seed: the episode seed (faults and perturbations).
        monitor_config: the monitor config used when ``spr demo`` is given none: a MonitorConfig
            JSON file or ``preset:NAME``.
        chosen: whether the scenario was chosen to show a rewind that helps.
        fault_name: a named fault of ``spr eval``'s suites
            (:func:`~spr_reference.conditions.fault_kinds.named_fault`, e.g. ``"push"``) instead of
            the drop above, or ``None``.
        home_rewind: the rewind is driven to the arm's start pose by a pose controller
            (:class:`~spr_reference.expert.home.HomeRewind`, ``spr eval``'s ``+home``).
    """

    task: str
    init_state: int
    max_steps: int
    trigger: str
    delay: int
    duration: int
    story: str
    image_size: int = 128
    seed: int = 0
    monitor_config: str = "preset:paper"
    chosen: bool = True
    fault_name: str | None = None
    home_rewind: bool = False

    def fault(self) -> Any:
        """The harness fault spec."""
        from spr_reference.conditions import DropObject, Trigger

        if self.fault_name is not None:
            from spr_reference.conditions.fault_kinds import named_fault

            return named_fault(self.fault_name)
        return DropObject(trigger=Trigger(on=self.trigger, delay=self.delay), duration=self.duration)


CHECKPOINT_DEMO: Final = DemoSetup(
    "lift",
    0,
    200,
    "grasped",
    3,
    25,
    "the gripper opens 3 steps after the grasp: the cube drops while being lifted",
)
"""The scenario with the shipped ``lift`` checkpoint."""

EXPERT_DEMO: Final = DemoSetup(
    "stack", 0, 400, "lifted", 5, 15, "the gripper opens while the red cube is carried: it drops in transport"
)
"""The scenario with the scripted expert (used when no checkpoint ships, or ``--policy expert``)."""

LIBERO_OBJECT_DEMO: Final = DemoSetup(
    "libero_object/2",
    41,
    280,
    "grasped",
    3,
    25,
    "the gripper opens 3 steps after the grasp: the salad dressing drops back while being lifted",
    seed=1070588378,  # episode_seed(0, "libero_object/2", "drop", 41): episode 41 of spr eval --suite drop
)
"""The LIBERO-Object scenario: held-out initial state 41 of ``libero_object/2`` (the salad dressing
in the basket), the drop of ``spr eval --suite drop`` and its seed; 280 steps (LIBERO's limit)."""

HOME_MONITOR_CONFIG: Final = str(Path(__file__).with_name("demo_configs") / "libero_object_home.json")
"""The monitor config of :data:`LIBERO_OBJECT_PUSH_DEMO`: ``cal_app_h8g`` of docs/results.md (the
debounced count regression, the count and approach stalls, ``empty_grasp``; calibrated on
fresh-state rollouts; the rewind lasts until the plan is back home, at most 8 queries)."""

LIBERO_OBJECT_PUSH_DEMO: Final = DemoSetup(
    "libero_object/1",
    42,
    280,
    "grasped",
    0,
    0,
    "a 60 N push on the arm at step 20 throws the approach off: the gripper closes next to the "
    "cream cheese, on nothing",
    seed=1232473343,  # episode_seed(0, "libero_object/1", "faults", 42): spr eval --suite faults, episode 42
    monitor_config=HOME_MONITOR_CONFIG,
    fault_name="push",
    home_rewind=True,
)
"""The LIBERO-Object scenario of the rewind driven home: held-out initial state 42 of
``libero_object/1`` (the cream cheese in the basket), the push of ``spr eval --suite faults``
(its episode 42) and its seed, the ``spr+cal_app_h8g+home`` policy; 280 steps. Recorded in
``benchmarks/results/libero_object_home_faults`` at 560 steps: without the monitor it never
grasps; with it ``empty_grasp`` fires at step 48 and the episode succeeds at step 195."""

DEMOS: Final[dict[str, DemoSetup]] = {
    s.task: s for s in (CHECKPOINT_DEMO, LIBERO_OBJECT_PUSH_DEMO, LIBERO_OBJECT_DEMO)
}
"""The chosen scenarios of the shipped checkpoints, by task."""


def demo_setup(task: str) -> DemoSetup:
    """The scenario of ``task``: a chosen one (:data:`DEMOS`), else the evaluation's drop episode on
    the same initial state.

    Raises:
        ValueError: ``task`` is neither a chosen scenario's task nor ``libero_object/<index>``
            (the message lists the valid ones).
    """
    if task in DEMOS:
        return DEMOS[task]
    suite, sep, index = task.partition("/")
    if suite == "libero_object" and sep and index.isdigit():
        from spr_reference.eval.episode import episode_seed

        return replace(
            LIBERO_OBJECT_DEMO,
            task=task,
            story="the gripper opens 3 steps after the grasp: the object drops back while being lifted",
            seed=episode_seed(0, task, "drop", LIBERO_OBJECT_DEMO.init_state),
            chosen=False,
        )
    raise ValueError(f"--task {task!r}: a demo runs on {', '.join(sorted(DEMOS))} or libero_object/<index>")


def demo_checkpoint(task: str) -> Path:
    """The shipped checkpoint that plays ``task`` (the task's own file, else its suite's)."""
    from spr_reference.eval.policies import default_checkpoint_dir
    from spr_reference.model.checkpoint_files import find_checkpoint

    return find_checkpoint(default_checkpoint_dir(), task)


def choose_policy(choice: str, task: str | None = None) -> tuple[str, DemoSetup]:
    """``("checkpoint", setup)`` or ``("expert", setup)`` for ``--policy choice`` and ``--task``.

    Without ``task``: the ``lift`` checkpoint's scenario, or the expert on :data:`EXPERT_DEMO`.
    With ``task``: that task's scenario (:func:`demo_setup`), played by its shipped checkpoint or
    by the expert.

    Raises:
        ValueError: an unknown ``task``.
        FileNotFoundError: ``choice="spr"`` and no checkpoint ships for the task.
        ImportError: ``choice="spr"`` without torch or safetensors.
    """
    setup = CHECKPOINT_DEMO if task is None else demo_setup(task)
    if choice in ("auto", "spr"):
        path = demo_checkpoint(setup.task)
        if path.is_file():
            try:
                import safetensors  # noqa: F401
                import torch  # noqa: F401

                return "checkpoint", setup
            except ImportError as err:
                if choice == "spr":
                    raise ImportError(f"the checkpoint needs torch and safetensors: {err}") from None
                _log.warning("cannot load the checkpoint (%s); using the scripted expert", err)
        elif choice == "spr":
            raise FileNotFoundError(
                f"no shipped checkpoint at {path}; train one (docs/model.md section 8) or use --policy expert"
            )
    return "expert", EXPERT_DEMO if task is None else setup
