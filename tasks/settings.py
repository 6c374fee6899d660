"""The settings table: the paper's hyperparameters of each method on each task.

One row per (task, method), like mujoco_playground's ``config/``: the ``"paper"``
preset's base in :func:`into_jax.hyperparameters` and :func:`into_jax.make_controller`
(the ``"recommended"`` preset overlays it; keyword overrides win over both). Building
a bundled task registers its rows into :data:`into_jax.methods.SETTINGS`
(:func:`register`; the library never imports ``into_jax.tasks``: it only reads the
table). Importing this module changes nothing.

``into``, ``mppi``, ``naive``, ``ilqg``: the paper's settings of its four methods
(``K``, ``lambda``, ``beta``, ``k``, ``Sigma``). Beyond the paper: ``into-adaptive``
has the paper's InTO ``K`` and ``beta`` only (no ``lambda`` or ``k``: those are
automatic, the same settings on every task);
``ps`` and ``cem`` are samplers at MPPI's sample count (the sampling-only budget);
``gradshoot`` and ``ilqg`` take their factories' defaults.

A task of your own registers its rows the same way
(:func:`into_jax.methods.register_settings`), or passes
``make_task(..., defaults={method: {...}})``, which replaces the table's row of each
method it names (:func:`into_jax.methods.task_settings`).
"""

from __future__ import annotations

from typing import Any

# task -> method -> settings.
PAPER_SETTINGS: dict[str, dict[str, dict[str, Any]]] = {
    "cartpole": {
        "into": dict(num_samples=3, lambda_=0.1, beta=1e-3, k=1.0, noise_sigma=0.25),
        "mppi": dict(num_samples=3, lambda_=0.1, noise_sigma=0.25),
        "naive": dict(num_samples=3, lambda_=0.1, noise_sigma=0.25),
        "ilqg": dict(),
        "into-adaptive": dict(num_samples=3, beta=1e-3),
        "ps": dict(num_samples=3, noise_sigma=0.25),
        "cem": dict(num_samples=3, num_elites=1, noise_sigma=0.25),
        "gradshoot": dict(),
    },
    "finger_spinner": {
        "into": dict(num_samples=10, lambda_=0.5, beta=0.25, k=1.0, noise_sigma=0.25),
        "mppi": dict(num_samples=30, lambda_=0.5, noise_sigma=0.25),
        "naive": dict(num_samples=30, lambda_=0.5, noise_sigma=0.25),
        "ilqg": dict(),
        "into-adaptive": dict(num_samples=10, beta=0.25),
        "ps": dict(num_samples=30, noise_sigma=0.25),
        "cem": dict(num_samples=30, num_elites=3, noise_sigma=0.25),
        "gradshoot": dict(),
    },
    "push_object": {
        "into": dict(num_samples=50, lambda_=0.25, beta=1.0, k=1.0, noise_sigma=0.25),
        "mppi": dict(num_samples=80, lambda_=0.25, noise_sigma=0.25),
        "naive": dict(num_samples=80, lambda_=0.25, noise_sigma=0.25),
        "ilqg": dict(),
        "into-adaptive": dict(num_samples=50, beta=1.0),
        "ps": dict(num_samples=80, noise_sigma=0.25),
        "cem": dict(num_samples=80, num_elites=8, noise_sigma=0.25),
        "gradshoot": dict(),
    },
    "obstacle_avoidance": {
        "into": dict(num_samples=50, lambda_=0.1, beta=20.0, k=1.0, noise_sigma=0.25),
        "mppi": dict(num_samples=100, lambda_=0.1, noise_sigma=0.25),
        "naive": dict(num_samples=100, lambda_=0.1, noise_sigma=0.25),
        "ilqg": dict(),
        "into-adaptive": dict(num_samples=50, beta=20.0),
        "ps": dict(num_samples=100, noise_sigma=0.25),
        "cem": dict(num_samples=100, num_elites=10, noise_sigma=0.25),
        "gradshoot": dict(),
    },
}


def paper_settings(task_name: str, method: str) -> dict[str, Any]:
    """The table's row for ``method`` on the task ``task_name`` (a fresh dict).

    Examples:
      >>> from into_jax.tasks.settings import paper_settings
      >>> paper_settings("cartpole", "mppi")
      {'num_samples': 3, 'lambda_': 0.1, 'noise_sigma': 0.25}
      >>> paper_settings("push_object", "into")["num_samples"]
      50
    """
    if task_name not in PAPER_SETTINGS:
        raise ValueError(
            f"task_name: no settings for {task_name!r}; known: {', '.join(PAPER_SETTINGS)}"
        )
    rows = PAPER_SETTINGS[task_name]
    if method not in rows:
        raise ValueError(
            f"method: no settings for {method!r} on {task_name}; known: {', '.join(rows)}"
        )
    return dict(rows[method])


def register(task_name: str | None = None) -> None:
    """Registers the rows of the task ``task_name`` (``None``: every bundled task) into
    :data:`into_jax.methods.SETTINGS`, keeping any row already registered for that task
    and method. Idempotent; each bundled task's ``make`` calls it with its own name.

    Examples:
      >>> from into_jax import methods
      >>> from into_jax.tasks.settings import register
      >>> register("cartpole")
      >>> methods.SETTINGS["cartpole", "mppi"]
      {'num_samples': 3, 'lambda_': 0.1, 'noise_sigma': 0.25}
    """
    from into_jax import methods

    names = list(PAPER_SETTINGS) if task_name is None else [task_name]
    for name in names:
        if name not in PAPER_SETTINGS:
            raise ValueError(
                f"task_name: no settings for {name!r}; known: {', '.join(PAPER_SETTINGS)}"
            )
        for method, settings in PAPER_SETTINGS[name].items():
            if (name, method) not in methods.SETTINGS:
                methods.register_settings(name, method, settings)
