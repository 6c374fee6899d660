"""Method registry: ``make_controller("into", task, lambda_=0.2)``.

A task's ``defaults[method]`` supply the paper's hyperparameters; keyword
overrides win. :data:`PAPER_METHODS` are the paper's four (Table I); the rest are
beyond the paper: ``into-adaptive`` (InTO with automatic ``lambda`` and ``k``,
:mod:`into_jax.adaptive`), ``ps`` (predictive sampling), ``cem`` and ``gradshoot``
(first-order shooting with optax).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from into_jax.adaptive import into_adaptive
from into_jax.cem import cem
from into_jax.controller import Controller
from into_jax.gradshoot import gradshoot
from into_jax.ilqg import ilqg
from into_jax.into import into
from into_jax.mppi import mppi
from into_jax.naive import naive
from into_jax.ps import ps
from into_jax.task import METHODS as _TASK_METHODS
from into_jax.task import Task

METHODS: dict[str, Callable[..., Controller]] = {
    "into": into,
    "mppi": mppi,
    "naive": naive,
    "ilqg": ilqg,
    "into-adaptive": into_adaptive,
    "ps": ps,
    "cem": cem,
    "gradshoot": gradshoot,
}
PAPER_METHODS: tuple[str, ...] = ("into", "mppi", "naive", "ilqg")
assert tuple(METHODS) == _TASK_METHODS


def names() -> list[str]:
    """Every registered method, the paper's four first."""
    return list(METHODS)


def hyperparameters(method: str, task: Task, **overrides: Any) -> dict[str, Any]:
    """The task's defaults for ``method`` updated by ``overrides``."""
    if method not in METHODS:
        raise ValueError(f"method: unknown method {method!r}; known: {', '.join(METHODS)}")
    return {**task.defaults.get(method, {}), **overrides}


def make_controller(method: str, task: Task, **overrides: Any) -> Controller:
    """Builds the controller ``method`` for ``task`` with its default hyperparameters."""
    params = hyperparameters(method, task, **overrides)  # validates the name first
    return METHODS[method](task, **params)
