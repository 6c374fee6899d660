"""Task registry: ``tasks.names()`` and ``tasks.get(name, **overrides)``.

``from into_jax import tasks``: the repository's ``tasks/`` folder is installed as
``into_jax.tasks`` (``pyproject.toml``), and that is its only name. One module per task
with its MJCF beside it; each has ``default_config()`` and ``make(**overrides)``. The
methods' settings on each task are one table, :mod:`into_jax.tasks.settings`; building
a task registers its rows into :data:`into_jax.methods.SETTINGS`
(:func:`into_jax.tasks.settings.register`); importing changes nothing.
"""

from __future__ import annotations

if __name__ != "into_jax.tasks":  # imported as the top-level ``tasks``
    raise ImportError(
        f"{__name__}: the bundled tasks are the package into_jax.tasks; import them as "
        "`from into_jax import tasks`"
    )

import importlib
from typing import Any

from into_jax.task import Task

_REGISTRY = {
    "cartpole": "into_jax.tasks.cartpole",
    "finger_spinner": "into_jax.tasks.finger_spinner",
    "push_object": "into_jax.tasks.push_object",
    "obstacle_avoidance": "into_jax.tasks.obstacle_avoidance",
}


def names() -> list[str]:
    """Registered task names.

    Examples:
      >>> from into_jax import tasks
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
      >>> from into_jax import tasks
      >>> config = tasks.default_config("cartpole")
      >>> config["horizon"], config["episode_steps"]
      (75, 1500)
      >>> "defaults" in config  # the methods' settings are tasks.settings' table
      False
    """
    if name not in _REGISTRY:
        raise ValueError(f"task: unknown task {name!r}; known tasks: {', '.join(_REGISTRY)}")
    return importlib.import_module(_REGISTRY[name]).default_config()
