"""Task registry: ``tasks.names(group=...)`` and ``tasks.get(name, **overrides)``.

``from into_jax import tasks``: the repository's ``tasks/`` folder is installed as
``into_jax.tasks`` (``pyproject.toml``), and that is its only name. One module per task
with its MJCF beside it; each has ``default_config()`` and ``make(**overrides)``.

Two groups. ``"paper"`` (the default of :func:`names`): the paper's four, whose methods'
settings are one table, :mod:`into_jax.tasks.settings`; building one registers its rows
into :data:`into_jax.methods.SETTINGS` (:func:`into_jax.tasks.settings.register`);
importing changes nothing. ``"untuned"``: tasks after standard control suites (a
pendulum swing-up, a two-link reacher to a random target, the contact task Push-T),
each built only through :func:`into_jax.make_task` with no method settings of its own:
what a user's new task is, where every method runs at its defaults. ``"all"``: both.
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
    "pendulum": "into_jax.tasks.pendulum",
    "reacher": "into_jax.tasks.reacher",
    "push_t": "into_jax.tasks.push_t",
}
_GROUPS = {
    "paper": ("cartpole", "finger_spinner", "push_object", "obstacle_avoidance"),
    "untuned": ("pendulum", "reacher", "push_t"),
}
GROUPS = (*_GROUPS, "all")


def names(group: str = "paper") -> list[str]:
    """The registered task names of ``group``.

    Args:
      group: ``"paper"`` (the paper's four, with their settings table), ``"untuned"``
        (tasks after standard control suites with no method settings of their own) or
        ``"all"`` (both, the paper's first).

    Raises:
      ValueError: an unknown ``group``, naming the groups.

    Examples:
      >>> from into_jax import tasks
      >>> tasks.names()
      ['cartpole', 'finger_spinner', 'push_object', 'obstacle_avoidance']
      >>> tasks.names(group="untuned")
      ['pendulum', 'reacher', 'push_t']
      >>> len(tasks.names(group="all"))
      7
    """
    if group == "all":
        return [n for members in _GROUPS.values() for n in members]
    if not isinstance(group, str) or group not in _GROUPS:
        raise ValueError(f"group: must be one of {', '.join(GROUPS)}; got {group!r}")
    return list(_GROUPS[group])


def get(name: str, **overrides: Any) -> Task:
    """Builds the task ``name`` (of any group); overrides replace entries of its
    ``default_config()``."""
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
