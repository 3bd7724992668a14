"""stagetrack: which step of an assembly a worker is at, online, from action recognition."""

from stagetrack.errors import DataError
from stagetrack.task import Task, builtin_tasks, load_task
from stagetrack.trial import Trial

__all__ = ["DataError", "Task", "Trial", "builtin_tasks", "load_task"]
__version__ = "0.1.0"
