"""The registry of tasks (tasks/base.py is the interface): `TASKS` by name, `get_task(name)`, `register_task`.

A new task is a base.Task subclass with its models: a module under tasks/ with one instance added to TASKS below,
or, from outside the package (a user's own module, a test), `register_task(MyTask())` before its scenario is
built (tests/peg_task.py is one, run by tests/test_third_task.py). docs/adding_a_task.md says how.
"""

from typing import Dict

from cardswipe_drake.scenario import ScenarioError
from cardswipe_drake.tasks.base import Task
from cardswipe_drake.tasks.card_swipe import CardSwipeTask
from cardswipe_drake.tasks.key_lock.task import KeyLockTask

CARD_SWIPE = CardSwipeTask()
KEY_LOCK = KeyLockTask()
TASKS: Dict[str, Task] = {task.name: task for task in (CARD_SWIPE, KEY_LOCK)}


def register_task(task: Task) -> Task:
    """Adds `task` to TASKS under task.name (a scenario's `task:` can then name it) and returns it. A ValueError if
    the name is taken by another task or `task` is not a Task. Processes started later (the experiment pool's
    workers) import the registry afresh: register the task in the module their runner factory imports, or run
    with one worker."""
    if not isinstance(task, Task):
        raise ValueError(f"register_task: expected a tasks.base.Task instance, got {type(task).__name__}")
    name = getattr(task, "name", None)
    if not isinstance(name, str) or not name:
        raise ValueError(f"register_task: {type(task).__name__}.name: expected a non-empty string, got {name!r}")
    if name in TASKS and TASKS[name] is not task:
        raise ValueError(f"register_task: the name {name!r} is taken by {type(TASKS[name]).__name__}")
    TASKS[name] = task
    return task


def get_task(name: str) -> Task:
    """The task called `name` (the scenario's `task`); otherwise a ValueError (a ScenarioError, so the CLI exits
    2) naming it and the known tasks."""
    if name not in TASKS:
        raise ScenarioError(f"scenario field task = {name!r}: unknown task; expected one of {', '.join(sorted(TASKS))}")
    return TASKS[name]
