"""Defaults from rules: each method's settings derived from the task.

A task that nobody tuned (a user's ``make_task``, the bundled untuned tasks) has no row in
the settings table; :func:`rule_settings` gives every built-in method its settings there,
from the task alone. Each rule says what it reads and why (the constants are
:class:`Rules`' fields, :data:`RULES`; ``docs/FIDELITY.md``, "Defaults from rules", says
where each constant was chosen):

* **samples**: ``num_samples = RULES.num_samples`` (128) for every sampler (``mppi``,
  ``naive``, ``into``, ``into-adaptive``, ``ps``, ``cem``): sized for sampling alone, as
  hydrax sizes predictive sampling, MPPI and CEM on its cartpole, not at another method's
  count.
* **noise**: the sampling standard deviation of control ``i`` is ``noise_fraction *
  (u_upper_i - u_lower_i) / 2`` (``noise_sigma``, a variance: its square), and
  ``noise_fallback_std`` where the control has no upper or no lower bound. A scalar where
  every control has the same, else one variance per control. At ``noise_fraction = 0.5``
  a ``ctrlrange`` of ``-1 1`` gives ``0.25``, the paper's on all four of its tasks.
* **temperature**: ``temperature="normalized"`` with ``lambda_ = lambda_n``: the cost
  term is ``-(S - min S) / (lambda_n (max S - min S))`` (:func:`into_jax.sampler.cost_term`),
  so multiplying every cost by a constant changes no weight.
* **beta** (InTO, ``beta_rule="fixed"``, the paper's): ``beta = beta_scale * s^2 * h``
  with ``s^2`` the mean noise variance and ``h`` the control curvature (below). ``beta``
  weights the iLQG term ``(u - u_iLQG)' Quu (u - u_iLQG) / (2 beta)`` and scales the
  samples drawn from iLQG's distribution ``N(u_iLQG, beta Quu^-1)``: since ``Quu >= h``
  in the cost's units, ``beta Quu^-1`` is at most the noise's covariance, and both keep
  their size when the costs are scaled. ``into-adaptive``'s ``beta`` (its ``beta_0``) is
  the same. (``beta_rule="ratio"``, ``beta`` per step at an iLQG term as wide as the cost
  term's, is free of the scale too, but it drew ``beta`` up to 7 and 260 times this on
  the pendulum and the reacher, and InTO then followed its wide samples from iLQG's
  distribution rather than ``u_iLQG``: ``docs/FIDELITY.md``, "Defaults from rules".)
* **iLQG**: one iteration per control step from the shifted plan (``iterations = 1``, the
  authors'), up to ``cold_iterations`` (20) from a zero plan (``docs/FIDELITY.md``, "iLQG
  from a cold start"), and the Levenberg-Marquardt schedule measured in the cost's units:
  ``mu_init = mu_min = mu_floor * h``, ``mu_max = mu_ceiling * h``. Every quantity iLQG
  compares is then relative (``tol``, ``z_min``, the line search), so scaling the costs
  leaves its plans the same. For every method that takes iLQG's keys.
* **CEM**: ``num_elites = max(1, round(elite_fraction * num_samples))`` (the table's
  rows are a tenth of MPPI's count too) and ``min_std = min_std_fraction`` (0.2, hydrax's
  cartpole CEM: ``sigma_min / sigma_start = 0.1 / 0.5``) times the smallest initial
  standard deviation. ``std`` is carried between control steps, so the floor is what it
  narrows to: at 0.1 of the initial std the cartpole stayed hanging.
* **gradshoot**: Adam's step ``learning_rate = learning_rate_fraction`` times the
  smallest half range of the controls (``noise_fallback_std`` for an unbounded one): Adam
  moves each control by about its step per update whatever the gradient's scale.

``h``, the **control curvature**, is the mean of the diagonal of the running cost's Hessian
in ``u`` at ``(task.x0, 0)``, ``1`` where that is not a finite number ``> 0`` (a cost
without a control term).

Where the rules lie among a method's settings is :func:`into_jax.methods.hyperparameters`'
business: beneath the presets on a task without settings of its own, and, for the methods
beyond the paper, as their recommended preset over the settings table's row.
"""

from __future__ import annotations

import weakref
from collections.abc import Iterable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from into_jax.checks import check_int, check_positive
from into_jax.ilqg import COLD_ITERATIONS
from into_jax.task import Task


class Rules(NamedTuple):
    """The rules' constants (module docstring; ``docs/FIDELITY.md``, "Defaults from rules").

    Attributes:
      num_samples: ``K`` of every sampler.
      noise_fraction: the sampling standard deviation as a fraction of a control's half
        range.
      noise_fallback_std: the standard deviation of a control without both bounds (in
        the control's units).
      lambda_n: the normalised temperature (dimensionless).
      beta_scale: the fixed ``beta`` over ``s^2 h`` (mean noise variance times the
        control curvature).
      iterations: iLQG's iterations per control step from a warm start.
      cold_iterations: iLQG's most iterations from a zero plan.
      mu_floor: ``mu_init = mu_min`` over the control curvature ``h``.
      mu_ceiling: ``mu_max`` over ``h``.
      elite_fraction: CEM's elites as a fraction of its samples.
      min_std_fraction: CEM's floor of the standard deviation over its initial one.
      learning_rate_fraction: gradshoot's Adam step over the smallest half range.
    """

    num_samples: int = 128
    noise_fraction: float = 0.5
    noise_fallback_std: float = 1.0
    lambda_n: float = 0.1
    beta_scale: float = 1.0
    iterations: int = 1
    cold_iterations: int = COLD_ITERATIONS
    mu_floor: float = 1e-6
    mu_ceiling: float = 1e10
    elite_fraction: float = 0.1
    min_std_fraction: float = 0.2
    learning_rate_fraction: float = 0.05


RULES = Rules()

# Which rules each built-in method takes (in this order). A method registered by a user
# takes only the iLQG rule, where it has iLQG's keys.
SAMPLES, NOISE, TEMPERATURE, BETA, ILQG, CEM, STEP = (
    "samples",
    "noise",
    "temperature",
    "beta",
    "ilqg",
    "cem",
    "learning_rate",
)
METHOD_RULES: dict[str, tuple[str, ...]] = {
    "into": (SAMPLES, NOISE, TEMPERATURE, BETA, ILQG),
    "mppi": (SAMPLES, NOISE, TEMPERATURE),
    "naive": (SAMPLES, NOISE, TEMPERATURE, ILQG),
    "ilqg": (ILQG,),
    "into-adaptive": (SAMPLES, NOISE, BETA, ILQG),
    "ps": (SAMPLES, NOISE, ILQG),
    "cem": (SAMPLES, NOISE, CEM),
    "gradshoot": (STEP,),
}


class RuleValue(NamedTuple):
    """One setting a rule gives: its ``value``, the ``rule`` (a name of
    :data:`METHOD_RULES`' entries) and ``how``, the formula with the task's numbers."""

    value: Any
    rule: str
    how: str


RULE_NAMES = (SAMPLES, NOISE, TEMPERATURE, BETA, ILQG, CEM, STEP)
_INTS = {"num_samples": 2, "iterations": 1, "cold_iterations": 1}


def _check_task(task: Any) -> None:
    if not isinstance(task, Task):
        raise TypeError(
            "task: expected an into_jax.Task (from into_jax.make_task or tasks.get), got "
            f"{type(task).__name__}"
        )


def check_rules(rules: Any) -> Rules:
    """``rules`` if it is a :class:`Rules` of valid constants: the integers ``>=`` their
    least (``num_samples >= 2``), every other field a finite number ``> 0``,
    ``elite_fraction <= 1``, ``mu_floor < mu_ceiling``; else a ``TypeError`` or
    ``ValueError`` naming the field (``rules.<field>``)."""
    if not isinstance(rules, Rules):
        raise TypeError(f"rules: expected an into_jax.rules.Rules, got {type(rules).__name__}")
    for field, value in rules._asdict().items():
        if field in _INTS:
            check_int(f"rules.{field}", value, _INTS[field])
        else:
            check_positive(f"rules.{field}", value)
    if rules.elite_fraction > 1:
        raise ValueError(f"rules.elite_fraction: must be <= 1, got {rules.elite_fraction!r}")
    if rules.mu_floor >= rules.mu_ceiling:
        raise ValueError("rules.mu_floor: must be below rules.mu_ceiling")
    return rules


def half_ranges(task: Task, fallback: float) -> np.ndarray:
    """``(u_upper - u_lower) / 2`` per control ``[nu]`` (float64), ``fallback`` (a
    finite number > 0) where a control lacks a bound."""
    _check_task(task)
    fallback = check_positive("fallback", fallback)
    lo = np.asarray(task.u_lower, np.float64)
    hi = np.asarray(task.u_upper, np.float64)
    half = (hi - lo) / 2.0
    return np.where(np.isfinite(half) & (half > 0), half, fallback)


_CURVATURE: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def control_curvature(task: Task) -> float:
    """``h``: the mean diagonal of ``d^2 l / du^2`` at ``(task.x0, 0)``, or 1 where that
    is not a finite number > 0. Computed once per task.

    Examples:
      >>> from into_jax import tasks
      >>> from into_jax.rules import control_curvature
      >>> control_curvature(tasks.get("pendulum"))  # l = ... + w_u u^2, w_u = 1
      2.0
    """
    _check_task(task)
    try:
        return _CURVATURE[task]
    except (KeyError, TypeError):
        pass
    u0 = jnp.zeros((task.nu,), jnp.float32)
    x0 = jnp.asarray(task.x0, jnp.float32)
    hess = jax.hessian(lambda u: task.running_cost(x0, u))(u0)
    h = float(np.mean(np.diag(np.asarray(hess, np.float64).reshape(task.nu, task.nu))))
    h = h if np.isfinite(h) and h > 0 else 1.0
    try:
        _CURVATURE[task] = h
    except TypeError:  # a task that cannot be weakly referenced is not cached
        pass
    return h


def _number(x: float) -> float:
    """A float rounded to 6 significant digits (settings are recorded as JSON)."""
    return float(f"{x:.6g}")


def _noise(task: Task, rules: Rules) -> tuple[Any, np.ndarray]:
    """``(noise_sigma, std [nu])``: a scalar variance where all controls agree."""
    bounded = np.isfinite(np.asarray(task.u_upper) - np.asarray(task.u_lower))
    std = np.where(bounded, rules.noise_fraction * half_ranges(task, 1.0), rules.noise_fallback_std)
    var = [_number(v) for v in std**2]
    return (var[0] if len(set(var)) == 1 else var), std


def explain_rules(
    task: Task, method: str, rules: Rules = RULES, only: Iterable[str] | None = None
) -> dict[str, RuleValue]:
    """The settings the rules give ``method`` on ``task``, each with its rule and formula.

    Args:
      task: the task the settings are derived from.
      method: a method name; one without an entry in :data:`METHOD_RULES` (a user's own)
        takes the iLQG rule where its keys include iLQG's (``valid``).
      rules: the constants.
      only: the rules to apply (names of :data:`METHOD_RULES`' entries), ``None``: all of
        the method's.

    Returns:
      ``{key: RuleValue}``, in the order of the method's rules.
    """
    _check_task(task)
    if not isinstance(method, str) or not method:
        raise TypeError(f"method: expected a method's name (a non-empty str), got {method!r}")
    check_rules(rules)
    names = METHOD_RULES.get(method, (ILQG,))
    if only is not None:
        if isinstance(only, str):
            raise TypeError(f"only: expected rule names (an iterable of str), got {only!r}")
        only = set(only)
        unknown = sorted(str(n) for n in only - set(RULE_NAMES))
        if unknown:
            raise ValueError(f"only: unknown rules {unknown}; known: {', '.join(RULE_NAMES)}")
        names = tuple(n for n in names if n in only)
    out: dict[str, RuleValue] = {}
    var, std = _noise(task, rules)
    frac, fb = rules.noise_fraction, rules.noise_fallback_std
    for name in names:
        if name == SAMPLES:
            out["num_samples"] = RuleValue(rules.num_samples, SAMPLES, "RULES.num_samples")
        elif name == NOISE:
            how = f"({frac} (u_upper - u_lower) / 2)^2 per control, std {fb} where unbounded"
            out["noise_sigma"] = RuleValue(var, NOISE, how)
        elif name == TEMPERATURE:
            out["temperature"] = RuleValue("normalized", TEMPERATURE, "lambda_ over the spread")
            out["lambda_"] = RuleValue(rules.lambda_n, TEMPERATURE, "RULES.lambda_n")
        elif name == BETA:
            h = control_curvature(task)
            s2 = float(np.mean(std**2))
            beta = _number(rules.beta_scale * s2 * h)
            how = f"{rules.beta_scale} * noise variance {_number(s2)} * control curvature {h:.6g}"
            out["beta"] = RuleValue(beta, BETA, how)
        elif name == ILQG:
            h = control_curvature(task)
            out["iterations"] = RuleValue(rules.iterations, ILQG, "RULES.iterations")
            out["cold_iterations"] = RuleValue(
                rules.cold_iterations, ILQG, "RULES.cold_iterations, from a zero plan"
            )
            for key, c in (("mu_init", rules.mu_floor), ("mu_min", rules.mu_floor)):
                out[key] = RuleValue(_number(c * h), ILQG, f"{c:g} * control curvature {h:.6g}")
            out["mu_max"] = RuleValue(
                _number(rules.mu_ceiling * h), ILQG, f"{rules.mu_ceiling:g} * control curvature"
            )
        elif name == CEM:
            elites = max(1, int(round(rules.elite_fraction * rules.num_samples)))
            how = f"max(1, round({rules.elite_fraction} * num_samples))"
            out["num_elites"] = RuleValue(elites, CEM, how)
            min_std = _number(rules.min_std_fraction * float(np.min(std)))
            how = f"{rules.min_std_fraction} * the smallest initial std"
            out["min_std"] = RuleValue(min_std, CEM, how)
        elif name == STEP:
            lr = _number(rules.learning_rate_fraction * float(np.min(half_ranges(task, fb))))
            how = f"{rules.learning_rate_fraction} * the smallest half range"
            out["learning_rate"] = RuleValue(lr, STEP, how)
    return out


def rule_settings(
    task: Task, method: str, rules: Rules = RULES, only: Iterable[str] | None = None
) -> dict[str, Any]:
    """``{key: value}`` of :func:`explain_rules` (a fresh dict).

    Examples:
      >>> from into_jax import tasks
      >>> from into_jax.rules import rule_settings
      >>> rule_settings(tasks.get("pendulum"), "mppi")
      {'num_samples': 128, 'noise_sigma': 0.25, 'temperature': 'normalized', 'lambda_': 0.1}
    """
    return {k: v.value for k, v in explain_rules(task, method, rules, only).items()}
