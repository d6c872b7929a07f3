"""Writes per-episode logs exactly as the public SPR evaluation does (a test fixture).

Transcribed from TingjunDai/SPRVLA, ``experiments/libero/run_libero_eval_vllm.py`` (commit d57e4b8):

- ``PromptManager`` (``update_subtask_count``, ``check_subtask_trigger``, ``update_state``,
  ``get_prompt``): the count rule and the prompt state, copied line by line;
- ``eval_libero``'s episode loop: warm-up steps not logged, the prompt taken *before* the query,
  ``update_state`` called after the answer and *before* the frames are annotated, one frame per
  executed action with ``timestep = t + action_num``, a failed model call executing one action and
  logging one all-null frame, ``t += action_num``, the chunk cut at ``done``;
- ``annotate_frame``'s annotation dict: ``subtask_count``, ``trajectory`` (``traj if traj else
  None``), ``subtask_points`` as ``{"index": i + 1, "position": position, "description": ...}``,
  ``reset_mode``, ``reset_counter`` and ``reset_duration`` (``None`` outside reset mode);
- ``save_rollout_video_dual``'s JSON file ``annotations/{DATE_TIME}--episode={i}--success={s}--task=
  {task[:50]}.json`` with ``episode``, ``success``, ``task``, ``checkpoint``, ``total_frames`` and
  ``frames``, written by ``json.dump(..., indent=2)``.

``extract_subtask_ps`` (``experiments/libero/sprvla.py``) returns positions as floats
(``[82.0, 146.0]``) and ``extract_trajectory`` integers where integral: the fixture's answers use the
same types. The model is replaced by a function from (query index, prompt) to an answer.
"""

from __future__ import annotations

import json
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

__all__ = ["EXAMPLES", "Answer", "PromptManager", "public_episode", "write_public_episode"]

DATE_TIME = "2025_01_01-00_00_00"


@dataclass(frozen=True)
class Answer:
    """What ``step`` returns for one query: the parsed count, trajectory and subtask goals."""

    count: int | None
    trajectory: list[list[float]] | None = None
    goals: list[dict[str, Any]] | None = None  # extract_subtask_ps: {"description", "position": [x, y]}
    chunk: int = 8


class PromptManager:
    """``PromptManager`` of run_libero_eval_vllm.py, without its prints."""

    def __init__(self) -> None:
        self.subtask_history: deque[int] = deque(maxlen=4)
        self.use_reset_prompt = False
        self.reset_prompt_counter = 0
        self.reset_prompt_duration = 3
        self.original_task_description: str | None = None

    def update_subtask_count(self, subtask_count: int | None) -> None:
        if subtask_count is not None:
            self.subtask_history.append(subtask_count)

    def check_subtask_trigger(self) -> bool:
        if len(self.subtask_history) < 3:
            return False
        history = list(self.subtask_history)
        if len(history) == 3:
            prev, current, next_val = history
            n_3 = None
        else:
            n_3, prev, current, next_val = history
        trigger_increase = current >= prev + 1 and next_val >= prev + 1
        trigger_decrease = current <= prev - 2 and next_val <= prev - 2
        if not (trigger_increase or trigger_decrease):
            return False
        if n_3 is not None:
            n_3_trigger_increase = current >= n_3 + 1 and next_val >= n_3 + 1
            n_3_trigger_decrease = current <= n_3 - 2 and next_val <= n_3 - 2
            if not (n_3_trigger_increase or n_3_trigger_decrease):
                return False
        return True

    def update_state(self, subtask_count: int | None) -> bool:
        if self.use_reset_prompt:
            self.reset_prompt_counter += 1
            if self.reset_prompt_counter >= self.reset_prompt_duration:
                self.use_reset_prompt = False
                self.reset_prompt_counter = 0
                self.subtask_history.clear()
            return True
        self.update_subtask_count(subtask_count)
        if self.check_subtask_trigger():
            self.use_reset_prompt = True
            self.reset_prompt_counter = 0
            return True
        return False

    def get_prompt(self, original_task_description: str) -> str:
        if self.original_task_description is None:
            self.original_task_description = original_task_description
        if self.use_reset_prompt:
            return "return to initial position"
        return self.original_task_description


def _annotation(
    traj: Any, sub_count: Any, sub_point: Any, use_reset: bool, counter: int, duration: int
) -> dict[str, Any]:
    # annotate_frame's annotation_data (the drawing is left out).
    data: dict[str, Any] = {
        "subtask_count": sub_count,
        "trajectory": traj if traj else None,
        "subtask_points": [],
        "reset_mode": use_reset,
        "reset_counter": counter if use_reset else None,
        "reset_duration": duration if use_reset else None,
    }
    if sub_point is not None and len(sub_point) > 0:
        for idx, subtask in enumerate(sub_point):
            data["subtask_points"].append(
                {
                    "index": idx + 1,
                    "position": subtask["position"],
                    "description": subtask.get("description", f"Subtask {idx + 1}"),
                }
            )
    return data


def public_episode(
    model: Callable[[int, str], Answer | None] | Sequence[Answer | None],
    *,
    task: str = "put the bowl on the plate",
    episode: int = 1,
    success_at: int | None = None,
    max_steps: int = 560,
    num_steps_wait: int = 10,
    checkpoint: str = "allenai/SPRVLA-libero-object",
) -> tuple[dict[str, Any], list[str]]:
    """One episode as the public loop logs it, and the prompt given at each query.

    Args:
        model: ``model(query index, prompt) -> Answer`` or ``None`` (the call raised), or a list
            of answers by query index (the loop ends when it runs out, as a step limit would).
        success_at: the env timestep (``t + action_num``) at which ``done`` becomes true.
    """
    answer_at = model if callable(model) else (lambda q, _p: model[q] if q < len(model) else "end")
    prompt_manager = PromptManager()
    frames: list[dict[str, Any]] = []
    prompts: list[str] = []
    t = num_steps_wait  # the warm-up steps are not logged
    done = False
    outer_done = False
    query = 0
    while t < max_steps + num_steps_wait and not outer_done:
        current_task_description = prompt_manager.get_prompt(task)
        answer = answer_at(query, current_task_description)
        if answer == "end":
            break
        prompts.append(current_task_description)
        wait = False
        if answer is not None:
            action_matrix = [[0.0] * 6 + [1.0] for _ in range(answer.chunk)]
            traj, sub_count, sub_point = answer.trajectory, answer.count, answer.goals
            prompt_manager.update_state(sub_count)
        else:
            action_matrix = [[0.0] * 6 + [-1.0]]
            traj = sub_count = sub_point = None
            wait = True
        action_num = 0
        for single_action in action_matrix:
            done = success_at is not None and t + action_num >= success_at
            frame = _annotation(
                traj,
                sub_count,
                sub_point,
                prompt_manager.use_reset_prompt,
                prompt_manager.reset_prompt_counter,
                prompt_manager.reset_prompt_duration,
            )
            frame["timestep"] = t + action_num
            frame["action"] = list(single_action)
            frame["done"] = done
            frames.append(frame)
            action_num += 1  # noqa: SIM113 (transcribed as written)
            if done:
                outer_done = True
                break
        if wait:
            action_num = 1
        t += action_num
        query += 1
        if done:
            break
    data = {
        "episode": episode,
        "success": bool(done),
        "task": task,
        "checkpoint": checkpoint,
        "total_frames": len(frames),
        "frames": frames,
    }
    return data, prompts


def write_public_episode(folder: str | Path, data: dict[str, Any]) -> Path:
    """Write ``data`` where and how ``save_rollout_video_dual`` writes its annotation JSON."""
    processed = data["task"].lower().replace(" ", "_").replace("\n", "_").replace(".", "_")[:50]
    name = f"{DATE_TIME}--episode={data['episode']}--success={data['success']}--task={processed}.json"
    path = Path(folder) / "annotations" / name
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w") as f:
        json.dump(data, f, indent=2)
    return path


GOALS = [
    {"description": "pick up the alphabet soup", "position": [82.0, 146.0]},
    {"description": "place it in the basket", "position": [178.0, 89.0]},
]


def answer(count: int, x: int) -> Answer:
    """An answer whose trajectory starts at ``x`` and whose goals are the last ``count`` of GOALS."""
    return Answer(count, [[x, 68], [x - 30, 109]], GOALS[-count:] if count else [])


def moving(counts: Sequence[int], start: int = 200) -> list[Answer | None]:
    """Answers of an arm that keeps moving: every query's trajectory differs."""
    return [answer(c, start - 3 * i) for i, c in enumerate(counts)]


EXAMPLES: list[tuple[list[Answer | None], int | None]] = [
    # (answers by query, success timestep): a success,
    (moving([2, 2, 2, 2, 1, 1, 1, 0]), 8 * 7 + 10 + 3),
    # the count rises after a drop: the public rule triggers at query 5 ([1, 1, 2, 2]); it fails,
    (moving([2, 2, 1, 1, 2, 2, 2, 2, 2, 2, 2, 2]), None),
    # the same rise, and the rewind rescues it,
    (moving([2, 2, 1, 1, 2, 2, 2, 2, 2, 1, 1, 0]), 8 * 11 + 10 + 2),
    # stuck: a failed model call, then the same plan again and again (float coordinates, as logged).
    ([answer(2, 150), None, *[Answer(2, [[140.0, 60.0], [120.0, 100.0]], GOALS) for _ in range(10)]], None),
]
"""Four episodes as the public loop would log them (the issue's reproduction)."""


if __name__ == "__main__":
    import sys

    for i, (answers, success_at) in enumerate(EXAMPLES, 1):
        print(write_public_episode(sys.argv[1], public_episode(answers, episode=i, success_at=success_at)[0]))
