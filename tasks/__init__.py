"""Task registry: ``tasks.names()`` and ``tasks.get(name, **overrides)``.

One module per task with its MJCF beside it; each has ``default_config()`` and
``make(**overrides)``. The methods' settings on each task are one table,
:mod:`tasks.settings`, registered into :data:`into_jax.methods.SETTINGS` on import.
"""

from __future__ import annotations

import importlib
from typing import Any

from into_jax.task import Task
from tasks import settings

settings.register()  # the (task, method) rows of the paper's settings

_REGISTRY = {
    "cartpole": "tasks.cartpole",
    "finger_spinner": "tasks.finger_spinner",
    "push_object": "tasks.push_object",
    "obstacle_avoidance": "tasks.obstacle_avoidance",
}


def names() -> list[str]:
    """Registered task names.

    Examples:
      >>> import tasks
      >>> tasks.names()
      ['cartpole', 'finger_spinner', 'push_object', 'obstacle_avoidance']
    """
    return list(_REGISTRY)


def get(name: str, **overrides: Any) -> Task:
    """Builds the task ``name``; overrides replace entries of its ``default_config()``."""
    if name not in _REGISTRY:
        raise ValueError(f"task: unknown task {name!r}; known tasks: {', '.join(_REGISTRY)}")
    return importlib.import_module(_REGISTRY[name]).make(**overrides)


def default_config(name: str) -> dict[str, Any]:
    """The settings ``get(name)`` builds from (a fresh dict; ``get``'s overrides replace entries).

    Examples:
      >>> import tasks
      >>> config = tasks.default_config("cartpole")
      >>> config["horizon"], config["episode_steps"]
      (75, 1500)
      >>> "defaults" in config  # the methods' settings are tasks.settings' table
      False
    """
    if name not in _REGISTRY:
        raise ValueError(f"task: unknown task {name!r}; known tasks: {', '.join(_REGISTRY)}")
    return importlib.import_module(_REGISTRY[name]).default_config()
