"""The registry of tasks (tasks/base.py is the interface): `TASKS` by name, `get_task(name)`.

A new task is a module under tasks/ with a base.Task subclass, its models and a scenario file; add one instance
of it to TASKS below.
"""

from typing import Dict

from cardswipe_drake.scenario import ScenarioError
from cardswipe_drake.tasks.base import Task
from cardswipe_drake.tasks.card_swipe import CardSwipeTask
from cardswipe_drake.tasks.key_lock.task import KeyLockTask

CARD_SWIPE = CardSwipeTask()
KEY_LOCK = KeyLockTask()
TASKS: Dict[str, Task] = {task.name: task for task in (CARD_SWIPE, KEY_LOCK)}


def get_task(name: str) -> Task:
    """The task called `name` (the scenario's `task`); otherwise a ValueError (a ScenarioError, so the CLI exits
    2) naming it and the known tasks."""
    if name not in TASKS:
        raise ScenarioError(f"scenario field task = {name!r}: unknown task; expected one of {', '.join(sorted(TASKS))}")
    return TASKS[name]
