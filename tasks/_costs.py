"""Cost sets of the bundled tasks: ``costs="paper"`` / ``"authors"`` and Q, Q_T, R overrides.

The paper's four tasks: each task module defines its presets ``{"paper": {...},
"authors": {...}}`` with the diagonals of ``Q`` (running), ``Q_T`` (terminal) and ``R``
(control), and
:func:`resolve` turns a task's ``costs``/``Q``/``Q_T``/``R`` config entries into
validated ``float32`` matrices. Explicit ``Q``/``Q_T``/``R`` win over the preset. The
untuned tasks weigh their costs by one rule (:data:`UNTUNED_RULE`) and take their
weights as scalar config entries (:func:`pop_weights`).

Accepted forms for ``Q``, ``Q_T`` (``n = nx``) and ``R`` (``n = nu``): a diagonal of
length ``n`` or an ``n x n`` matrix (nested lists, as ``into-bench --set
task.Q=[...]`` parses them from JSON, or arrays); ``R`` also takes a scalar
(``R = r I``). Matrices must be finite, symmetric and positive semi-definite.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import jax.numpy as jnp
import numpy as np

COST_SETS = ("paper", "authors")
WEIGHTS = ("Q", "Q_T", "R")


def check_costs_name(costs: Any) -> str:
    if not isinstance(costs, str) or costs not in COST_SETS:
        raise ValueError(f"costs: must be 'paper' or 'authors', got {costs!r}")
    return costs


def as_weight(value: Any, n: int, arg: str, *, scalar_ok: bool = False) -> np.ndarray:
    """``value`` (diagonal ``[n]``, matrix ``[n, n]``, or scalar if ``scalar_ok``) as
    an ``[n, n]`` float64 matrix; ``ValueError`` naming ``arg`` otherwise."""
    expected = f"a diagonal of length {n} or a {n}x{n} matrix" + (
        " or a scalar" if scalar_ok else ""
    )
    if isinstance(value, (str, bytes, Mapping)) or value is None:
        raise ValueError(f"{arg}: expected {expected}, got {value!r}")
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{arg}: expected {expected}, got {value!r}") from None
    if arr.ndim == 0 and scalar_ok:
        arr = float(arr) * np.eye(n)
    elif arr.shape == (n,):
        arr = np.diag(arr)
    elif arr.shape != (n, n):
        raise ValueError(f"{arg}: expected {expected}, got shape {arr.shape}: {value!r}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{arg}: entries must be finite, got {value!r}")
    if not np.allclose(arr, arr.T, rtol=0, atol=1e-12 * max(1.0, np.abs(arr).max())):
        raise ValueError(f"{arg}: the matrix must be symmetric, got {value!r}")
    if np.linalg.eigvalsh(arr).min() < -1e-9 * max(1.0, np.abs(arr).max()):
        raise ValueError(f"{arg}: must be positive semi-definite, got {value!r}")
    return arr


def resolve(
    presets: Mapping[str, Mapping[str, Any]],
    nx: int,
    nu: int,
    costs: Any = "paper",
    Q: Any = None,
    Q_T: Any = None,
    R: Any = None,
) -> tuple[str, dict[str, jnp.ndarray]]:
    """``(label, {"Q", "Q_T", "R"})``: the preset ``costs`` with explicit weights
    replacing its entries. ``label`` is ``costs``, or e.g. ``"authors+custom Q,R"``
    when some weight was given explicitly (for reports)."""
    costs = check_costs_name(costs)
    preset = presets[costs]
    given = {"Q": Q, "Q_T": Q_T, "R": R}
    sizes = {"Q": nx, "Q_T": nx, "R": nu}
    weights = {}
    for key in WEIGHTS:
        value = preset[key] if given[key] is None else given[key]
        weights[key] = jnp.asarray(
            as_weight(value, sizes[key], key, scalar_ok=key == "R"), jnp.float32
        )
    custom = [k for k in WEIGHTS if given[k] is not None]
    label = costs if not custom else f"{costs}+custom {','.join(custom)}"
    return label, weights


def split_config(config: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """``(cost entries, the rest)`` of a task config (the rest goes to ``Task``)."""
    rest = dict(config)
    cost = {k: rest.pop(k) for k in ("costs", *WEIGHTS) if k in rest}
    return cost, rest


# The untuned tasks (tasks.names(group="untuned")) weigh their costs by one rule, written
# once here and cited by each task's docstring.
UNTUNED_RULE = (
    "running cost: the goal's position terms, each weighted so that an error at the "
    "success tolerance costs 1 per step, and the control, a full control costing 1; "
    "terminal cost: the success criterion's position and velocity terms at 10 times that"
)


def pop_weights(config: dict[str, Any], keys: tuple[str, ...]) -> dict[str, float]:
    """Removes the scalar cost weights ``keys`` from a task config and returns them, in
    order, as floats; ``ValueError`` naming the key for one that is not a finite number
    ``>= 0`` (a bool or a string is refused, not converted)."""
    out = {}
    for key in keys:
        value = config.pop(key)
        ok = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(
            value, (bool, np.bool_)
        )
        if not ok or not np.isfinite(value) or value < 0:
            raise ValueError(f"{key}: must be a finite number >= 0, got {value!r}")
        out[key] = float(value)
    return out
