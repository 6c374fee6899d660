"""Method registry: ``make_controller("into", task, lambda_=0.2)``.

The one list of methods is :data:`METHODS`, filled by :func:`register_method` (the
built-in eight below; a user's own method registers the same way and is then known to
``make_controller``, ``hyperparameters`` and the CLI's ``--methods``).

The per-(task, method) settings table :data:`SETTINGS` supplies the paper's
hyperparameters (the ``"paper"`` preset's base): it is filled by
:func:`register_settings`; a bundled task registers its rows when it is built
(``into_jax.tasks.settings``; this library never imports ``into_jax.tasks``). A task's own
``Task.defaults[method]``, where it has one, replaces the table's entry for that task
(:func:`task_settings`); keyword overrides win over both. A task with neither for a
method gets the rules' settings beneath its presets (:mod:`into_jax.rules`); the methods
beyond the paper take them in their recommended (default) preset over the table's row
too (:data:`RULES_OVER_TABLE`). :func:`explain_hyperparameters` says where each value
came from.

:data:`PAPER_METHODS` are the paper's four (Table I); the rest are beyond the paper:
``into-adaptive`` (InTO with automatic ``lambda`` and ``k``, :mod:`into_jax.adaptive`),
``ps`` (predictive sampling), ``cem`` and ``gradshoot`` (first-order shooting with
optax).
"""

from __future__ import annotations

import inspect
import re
from collections.abc import Callable, Mapping
from typing import Any, NamedTuple

import numpy as np

from into_jax.adaptive import into_adaptive
from into_jax.cem import cem
from into_jax.controller import Controller
from into_jax.gradshoot import gradshoot
from into_jax.ilqg import ILQGParams, ilqg
from into_jax.into import into
from into_jax.mppi import mppi
from into_jax.naive import naive
from into_jax.ps import ps
from into_jax.rules import explain_rules
from into_jax.sampling import ilqg_config
from into_jax.task import Task

# The one list of methods: name -> factory ``f(task, **hyperparameters) -> Controller``.
# Filled by register_method below (and by users, for their own methods).
METHODS: dict[str, Callable[..., Controller]] = {}
_PAPER: list[str] = []


def register_method(
    name: str,
    factory: Callable[..., Controller],
    *,
    paper: bool = False,
    recommended: dict[str, Any] | None = None,
    paper_values: dict[str, Any] | None = None,
    rules_over_table: bool = False,
) -> None:
    """Adds ``factory`` to the registry under ``name``.

    Args:
      name: the method's name in :func:`make_controller` and the CLI (``into-bench
        run --methods NAME``); must be new.
      factory: ``factory(task, **hyperparameters) -> Controller``; its keyword-only
        parameters are the method's valid keys (:func:`valid_keys`), its defaults the
        values used when neither the task's table nor an override gives one.
      paper: one of the paper's four methods (Table I's columns, in registration order).
      recommended: an overlay of settings beyond the paper, the method's default preset
        (:data:`RECOMMENDED`); needs ``paper_values``, the paper's value of each of its
        keys (:data:`PAPER_VALUES`).
      rules_over_table: the recommended preset (then the default; needs ``recommended``,
        which may be ``{}``) puts the rules' settings (:mod:`into_jax.rules`, less
        iLQG's) over the settings table's row: for a method beyond the paper, whose row
        is the paper's sample budget, not its own (:data:`RULES_OVER_TABLE`).
    """
    if not isinstance(name, str) or not name or "[" in name or "," in name:
        raise ValueError(f"name: expected a non-empty string without '[' or ',', got {name!r}")
    if name in METHODS:
        raise ValueError(f"name: method {name!r} is already registered")
    if not callable(factory):
        raise TypeError(f"factory: expected a callable, got {type(factory).__name__}")
    if (recommended is None) != (paper_values is None) or (
        recommended is not None and recommended.keys() != paper_values.keys()
    ):
        raise ValueError("recommended, paper_values: give both, with the same keys")
    if rules_over_table and recommended is None:
        raise ValueError("rules_over_table: needs a recommended preset (recommended={} will do)")
    METHODS[name] = factory
    if paper:
        _PAPER.append(name)
    if recommended is not None:
        RECOMMENDED[name], PAPER_VALUES[name] = dict(recommended), dict(paper_values)
        DEFAULT_PRESET[name] = "recommended"
    if rules_over_table:
        RULES_OVER_TABLE.add(name)


def names() -> list[str]:
    """Every registered method, the paper's four first.

    Examples:
      >>> import into_jax
      >>> into_jax.method_names()
      ['into', 'mppi', 'naive', 'ilqg', 'into-adaptive', 'ps', 'cem', 'gradshoot']
    """
    return [*_PAPER, *(m for m in METHODS if m not in _PAPER)]


def paper_methods() -> tuple[str, ...]:
    """The paper's four methods (Table I's columns), in registration order.

    Examples:
      >>> from into_jax.methods import paper_methods
      >>> paper_methods()
      ('into', 'mppi', 'naive', 'ilqg')
    """
    return tuple(_PAPER)


# The per-(task, method) table of the paper's settings: (task name, method) -> settings.
# Filled by register_settings (building a bundled task registers its rows).
SETTINGS: dict[tuple[str, str], dict[str, Any]] = {}


def register_settings(task_name: str, method: str, settings: Mapping[str, Any]) -> None:
    """Records the settings of ``method`` on the task named ``task_name``.

    They are the ``"paper"`` preset's base for every :class:`~into_jax.task.Task` of
    that name (:func:`task_settings`); registering a row again replaces it.

    Args:
      task_name: the task's ``name`` (``Task.name``).
      method: a registered method (:func:`names`).
      settings: ``{hyperparameter: value}``, copied.

    Examples:
      >>> from into_jax import methods
      >>> methods.register_settings("my_arm", "mppi", {"num_samples": 64, "lambda_": 0.5})
      >>> methods.SETTINGS["my_arm", "mppi"]
      {'num_samples': 64, 'lambda_': 0.5}
      >>> del methods.SETTINGS["my_arm", "mppi"]
    """
    if not isinstance(task_name, str) or not task_name:
        raise ValueError(f"task_name: expected a non-empty string, got {task_name!r}")
    _check_method(method)
    if not isinstance(settings, Mapping):
        raise TypeError(f"settings: expected a mapping, got {type(settings).__name__}")
    SETTINGS[task_name, method] = dict(settings)


def task_settings(task: Task, method: str) -> dict[str, Any]:
    """The base settings of ``method`` on ``task``, before presets and overrides.

    ``task.defaults[method]`` where the task has its own entry (a per-task override,
    for tasks built with ``make_task(..., defaults=...)``), else the table's row
    ``SETTINGS[task.name, method]`` (:func:`register_settings`), else ``{}`` (the
    factory's own defaults). A fresh dict.
    """
    _check_method(method)
    _check_task(task)
    if method in task.defaults:
        return dict(task.defaults[method])
    return dict(SETTINGS.get((task.name, method), {}))


def own_settings(task: Task, method: str) -> str | None:
    """Where ``method``'s base settings on ``task`` come from: ``"task"``
    (``task.defaults[method]``), ``"table"`` (a row of :data:`SETTINGS`) or ``None`` (the
    task has none of its own for the method: the rules' settings lie beneath its presets).
    """
    _check_method(method)
    _check_task(task)
    if method in task.defaults:
        return "task"
    return "table" if (task.name, method) in SETTINGS else None


# Presets: "paper" is the task's row of the paper's settings (:func:`task_settings`);
# "recommended" overlays, for the methods that have one, the settings measured to work
# beyond the paper (docs/FIDELITY.md). A method without a recommendation has
# only "paper". DEFAULT_PRESET is what make_controller uses when no preset is named.
# PAPER_VALUES holds the paper's value of every key a recommendation sets, so that the
# settings of either preset, passed back as overrides, give the same controller.
RECOMMENDED: dict[str, dict[str, Any]] = {}
PAPER_VALUES: dict[str, dict[str, Any]] = {}
PRESETS: tuple[str, ...] = ("paper", "recommended")
DEFAULT_PRESET: dict[str, str] = {}
# The methods whose recommended preset takes the rules' settings over the table's row.
RULES_OVER_TABLE: set[str] = set()

# The recommended InTO (chosen on the tuning seeds 100-119; docs/FIDELITY.md, "Choosing
# the recommended InTO"): the zero-noise candidates, and half of the noisy samples drawn
# from iLQG's distribution N(u_iLQG, beta Quu^-1) with mixture-corrected weights.
register_method(
    "into",
    into,
    paper=True,
    recommended={"candidates": True, "proposal_share": 0.5},
    paper_values={"candidates": False, "proposal_share": 0.0},
)
register_method("mppi", mppi, paper=True)
register_method("naive", naive, paper=True)
register_method("ilqg", ilqg, paper=True)
# Beyond the paper, the table's rows are the paper's sample budget (MPPI's K or InTO's):
# the "paper" preset, a control at equal K. Their default is the rules' settings
# (into_jax.rules), over the row where the task has one; into-adaptive also takes the
# zero-noise candidates, as the recommended InTO does.
register_method(
    "into-adaptive",
    into_adaptive,
    recommended={"candidates": True},
    paper_values={"candidates": False},
    rules_over_table=True,
)
register_method("ps", ps, recommended={}, paper_values={}, rules_over_table=True)
register_method("cem", cem, recommended={}, paper_values={}, rules_over_table=True)
register_method("gradshoot", gradshoot, recommended={}, paper_values={}, rules_over_table=True)
PAPER_METHODS: tuple[str, ...] = paper_methods()  # the built-in four, for imports


def presets(method: str) -> tuple[str, ...]:
    """The presets ``method`` has: ``("paper",)`` or ``("paper", "recommended")``.

    Examples:
      >>> from into_jax.methods import presets
      >>> presets("into"), presets("mppi")
      (('paper', 'recommended'), ('paper',))
      >>> presets("lqr")
      Traceback (most recent call last):
      ...
      ValueError: method: unknown method 'lqr'; known: into, mppi, naive, ilqg, ...
    """
    _check_method(method)
    return PRESETS if method in RECOMMENDED else PRESETS[:1]


def _check_method(method: str) -> None:
    if not isinstance(method, str):
        raise TypeError(f"method: expected a method name (str), got {type(method).__name__}")
    if method not in METHODS:
        raise ValueError(f"method: unknown method {method!r}; known: {', '.join(METHODS)}")


class Setting(NamedTuple):
    """One setting of a controller and where it came from (:func:`explain_hyperparameters`).

    Attributes:
      value: the value ``make_controller`` passes (or the factory's default).
      source: one of :data:`SOURCES`: ``"override"`` (a keyword of the call),
        ``"preset"`` (the preset's overlay, :data:`RECOMMENDED` or :data:`PAPER_VALUES`),
        ``"task"`` (``task.defaults[method]``), ``"table"`` (the settings table's row:
        the paper's settings, :data:`SETTINGS`), ``"rule"`` (:mod:`into_jax.rules`) or
        ``"default"`` (the factory's default, or ``ILQGParams``' for iLQG's keys).
      detail: which one: the preset's name, the row's ``(task, method)``, the rule's
        name and formula (``"noise: (0.5 (u_upper - u_lower) / 2)^2 ..."``), or the
        factory's name.
    """

    value: Any
    source: str
    detail: str


SOURCES = ("override", "preset", "task", "table", "rule", "default")


def _preset_name(method: str, preset: str | None) -> str:
    name = DEFAULT_PRESET.get(method, "paper") if preset is None else preset
    if name not in presets(method):
        raise ValueError(
            f"preset: {method} has the presets {', '.join(presets(method))}; got {preset!r}"
        )
    return name


def _layers(
    method: str, task: Task, preset: str | None, overrides: Mapping[str, Any]
) -> list[tuple[dict[str, Setting], bool]]:
    """The layers of ``method``'s settings on ``task``, lowest first: ``[(settings,
    is_rules)]``, each ``{key: Setting}`` (:func:`hyperparameters` merges them)."""
    _check_method(method)
    _check_task(task)
    name = _preset_name(method, preset)
    own = own_settings(task, method)
    overlay = (RECOMMENDED if name == "recommended" else PAPER_VALUES).get(method, {})
    valid = set(valid_keys(method))
    ruled = {
        k: Setting(r.value, "rule", f"{r.rule}: {r.how}")
        for k, r in explain_rules(task, method).items()
        if k in valid
    }
    if own == "table" and name == "recommended" and method in RULES_OVER_TABLE:
        # Beyond the paper: the rules over the row (iLQG's keys stay the row's, as the
        # paper's methods keep the authors' iLQG on the paper's tasks).
        above = {k: v for k, v in ruled.items() if k not in ILQGParams._fields}
        ruled = {}
    else:
        above = {}
        if own is not None:
            ruled = {}
    where = f"task.defaults[{method!r}]" if own == "task" else f"SETTINGS{task.name, method}"
    base = {k: Setting(v, own or "table", where) for k, v in task_settings(task, method).items()}
    layers = [
        (ruled, True),
        (base, False),
        (above, True),
        ({k: Setting(v, "preset", name) for k, v in overlay.items()}, False),
        ({k: Setting(v, "override", "keyword") for k, v in overrides.items()}, False),
    ]
    given = {k: v.value for layer, rules in layers if not rules for k, v in layer.items()}
    if given.get(_ILQG) is not None:  # a whole ILQGParams given: its fields stand
        layers = [
            ({k: v for k, v in layer.items() if not (rules and k in ILQGParams._fields)}, rules)
            for layer, rules in layers
        ]
    return layers


def hyperparameters(
    method: str, task: Task, preset: str | None = None, **overrides: Any
) -> dict[str, Any]:
    """The settings ``make_controller(method, task, preset=..., **overrides)`` uses.

    ``preset="paper"``: the task's row of the paper's settings (:func:`task_settings`;
    with the paper's value of each key a recommendation sets, :data:`PAPER_VALUES`);
    ``"recommended"``: those with the method's recommended overlay (:data:`RECOMMENDED`);
    ``None``: the method's default preset (:data:`DEFAULT_PRESET`). Keyword overrides
    win over both. The rules' settings (:func:`into_jax.rules.rule_settings`, those of
    the keys the method takes) lie beneath both presets on a task without settings of
    its own for the method (:func:`own_settings`); for a method in
    :data:`RULES_OVER_TABLE` (``ps``, ``cem``, ``into-adaptive``, ``gradshoot``: beyond
    the paper), its recommended preset puts them, less iLQG's, over the table's row. The
    rules' iLQG keys are left out where a whole ``ilqg=ILQGParams(...)`` is given (its
    fields are the caller's). :func:`explain_hyperparameters` says where each value came
    from.

    Examples:
      Building the task loads its model (about a second); nothing is compiled.

      >>> import into_jax
      >>> from into_jax import tasks
      >>> task = tasks.get("cartpole")
      >>> into_jax.hyperparameters("mppi", task)
      {'num_samples': 3, 'lambda_': 0.1, 'noise_sigma': 0.25}
      >>> into_jax.hyperparameters("into", task, preset="paper", lambda_=0.2)["lambda_"]
      0.2
      >>> into_jax.hyperparameters("into", task)["candidates"]  # the recommended overlay
      True
      >>> into_jax.hyperparameters("ps", task)  # the rules' count, not MPPI's 3
      {'num_samples': 128, 'noise_sigma': 0.25}
      >>> into_jax.hyperparameters("ps", task, preset="paper")  # the table's row
      {'num_samples': 3, 'noise_sigma': 0.25}
      >>> into_jax.hyperparameters("mppi", task, preset="recommended")
      Traceback (most recent call last):
      ...
      ValueError: preset: mppi has the presets paper; got 'recommended'
    """
    out: dict[str, Any] = {}
    for layer, _ in _layers(method, task, preset, overrides):
        out.update({k: v.value for k, v in layer.items()})
    return out


def explain_hyperparameters(
    method: str, task: Task, preset: str | None = None, **overrides: Any
) -> dict[str, Setting]:
    """Every setting of ``make_controller(method, task, preset=..., **overrides)``, each
    with where it came from: ``{key: Setting(value, source, detail)}``.

    The keys of :func:`hyperparameters` (the same values), then every other key the
    method takes (:func:`valid_keys`) that has a default, as ``source="default"``
    (the factory's keyword default; ``ILQGParams``' field for iLQG's keys). Settings
    given inside a whole ``ilqg=ILQGParams(...)`` are that one key's.

    Examples:
      >>> import into_jax
      >>> from into_jax import tasks
      >>> why = into_jax.explain_hyperparameters("mppi", tasks.get("pendulum"), lambda_=0.5)
      >>> why["noise_sigma"]
      Setting(value=0.25, source='rule', detail='noise: (0.5 (u_upper - u_lower) / 2)^2 ...')
      >>> why["lambda_"].source, why["ess_target"]
      ('override', Setting(value=None, source='default', detail='mppi'))
    """
    out: dict[str, Setting] = {}
    for layer, _ in _layers(method, task, preset, overrides):
        out.update(layer)
    own = inspect.signature(METHODS[method]).parameters
    for key, (_, default) in _declared(method).items():
        if key not in out and default is not _EMPTY:
            out[key] = Setting(default, "default", method if key in own else "ILQGParams")
    return out


def make_controller(
    method: str, task: Task, preset: str | None = None, **overrides: Any
) -> Controller:
    """Builds the controller ``method`` for ``task`` from a preset of its settings.

    Args:
      method: a registered name (:func:`names`).
      task: the task; :func:`task_settings` gives the paper's settings on it.
      preset: ``"paper"`` or ``"recommended"`` (see :func:`hyperparameters`);
        ``None`` picks the method's default.
      **overrides: hyperparameters that replace the preset's. For the methods whose
        factory takes ``ilqg=ILQGParams(...)`` (``into``, ``naive``,
        ``into-adaptive``), iLQG's settings are flat keys (``mu_init=1e-3``) or
        ``ilqg=`` itself (flat keys replace its fields); see :func:`factory_arguments`.

    Examples:
      A misspelt hyperparameter is refused before anything is built:

      >>> import into_jax
      >>> from into_jax import tasks
      >>> into_jax.make_controller("mppi", tasks.get("cartpole"), lamda=0.2)
      Traceback (most recent call last):
      ...
      TypeError: mppi: unexpected hyperparameter 'lamda'; valid: ...
    """
    params = hyperparameters(method, task, preset, **overrides)  # checks method and task first
    return METHODS[method](task, **factory_arguments(method, params))


def sampler_form(method: str, arguments: Mapping[str, Any]) -> dict[str, Any] | None:
    """The keywords of :func:`into_jax.sampling.sampler_controller` that ``method``'s
    controller is, for the factory's ``arguments`` (:func:`factory_arguments`), or
    ``None`` where the method is not a configuration of the sampler (``cem``,
    ``gradshoot``). Methods with a form can share one program of traced variants.

    Examples:
      >>> from into_jax.methods import factory_arguments, sampler_form
      >>> form = sampler_form("ps", factory_arguments("ps", {"num_samples": 8}))
      >>> form["greedy"], form["candidates"], form["use_ilqg"]
      (True, True, False)
      >>> sampler_form("cem", {}) is None
      True
    """
    form = getattr(METHODS[method], "sampler_form", None) if method in METHODS else None
    if method not in METHODS:
        _check_method(method)
    return None if form is None else form(**arguments)


def _check_task(task: Any) -> None:
    if not isinstance(task, Task):
        raise TypeError(
            "task: expected an into_jax.Task (from into_jax.make_task or tasks.get), got "
            f"{type(task).__name__}"
        )


_ILQG = "ilqg"  # the factories' parameter for iLQG's settings, ILQGParams
_EMPTY = inspect.Parameter.empty
_WORD = re.compile(r"[A-Za-z_][A-Za-z0-9_.]*")


def _annotation_text(annotation: Any) -> str:
    """An annotation as text (``"float | None"``): the factories' modules postpone them."""
    if annotation is _EMPTY:
        return ""
    if isinstance(annotation, str):
        return annotation
    return getattr(annotation, "__forward_arg__", None) or getattr(
        annotation, "__name__", str(annotation)
    )


def _declared(method: str) -> dict[str, tuple[str, Any]]:
    """``{key: (annotation text, default)}`` of ``method``'s flat keys (:func:`valid_keys`)."""
    out = {
        n: (_annotation_text(p.annotation), p.default)
        for n, p in inspect.signature(METHODS[method]).parameters.items()
        if p.kind is p.KEYWORD_ONLY and n != _ILQG
    }
    for field in ILQGParams._fields:
        if field not in out:
            annotation = ILQGParams.__annotations__.get(field, _EMPTY)
            out[field] = (_annotation_text(annotation), ILQGParams._field_defaults.get(field))
    return out


def _loose_item(value: Any) -> Any:
    """The first string or bool in ``value`` (itself, or inside lists, tuples and NumPy
    arrays; not inside NamedTuples such as ``ILQGParams``), else ``None``."""
    if isinstance(value, (str, bytes, bool, np.bool_)):
        return value
    if type(value) in (list, tuple):
        for item in value:
            found = _loose_item(item)
            if found is not None:
                return found
    if isinstance(value, np.ndarray) and value.dtype.kind in "USb":
        return value.flat[0] if value.size else value
    return None


def _check_value_types(method: str, params: Mapping[str, Any]) -> None:
    """Refuses a string or a bool where ``method``'s factory declares neither.

    A value is checked, never converted: numbers are not parsed from strings
    (``lambda_="0.1"``) and ``True`` is not the number 1. Per key, the factory's
    annotation and default decide (for the flat iLQG keys, ``ILQGParams``' fields): a
    string may appear only where the annotation names ``str`` or the default is a
    string, a bool only where it names ``bool`` or the default is a bool; a key
    annotated ``Any`` (or not at all) without a default takes anything. Strings and
    bools are looked for in the value itself and in its lists, tuples and arrays
    (``noise_sigma=["0.1"]``). Ranges stay the factories' checks.

    Raises:
      TypeError: naming the key, what it takes and the value.
    """
    declared = _declared(method)
    for key, value in params.items():
        if key not in declared:
            continue  # an unknown key is factory_arguments' error
        annotation, default = declared[key]
        found = _loose_item(value)
        if found is None:
            continue
        words = set(_WORD.findall(annotation))
        free = (not words or "Any" in words) and (default is None or default is _EMPTY)
        expected = "numbers" if not words or "Any" in words else annotation
        got = f"{value!r:.80}" if found is value else f"{value!r:.80}, which holds {found!r}"
        if isinstance(found, (str, bytes, np.str_, np.bytes_)):
            if not (free or "str" in words or isinstance(default, str)):
                raise TypeError(
                    f"{key}: expected {expected}, got {got} (a string: strings are not converted)"
                )
        elif not (free or "bool" in words or isinstance(default, bool)):
            raise TypeError(f"{key}: expected {expected}, got {got} (a bool)")


def _takes_ilqg_config(method: str) -> bool:
    """``method``'s factory has the keyword-only parameter ``ilqg`` (an ``ILQGParams``)."""
    p = inspect.signature(METHODS[method]).parameters.get(_ILQG)
    return p is not None and p.kind is p.KEYWORD_ONLY


def valid_keys(method: str) -> tuple[str, ...]:
    """The flat hyperparameters ``method`` takes: its factory's keywords and, for the
    methods that run iLQG, iLQG's (:class:`into_jax.ilqg.ILQGParams`' fields) in place
    of the factory's ``ilqg`` sub-config.

    Examples:
      >>> from into_jax.methods import valid_keys
      >>> valid_keys("naive")
      ('num_samples', 'lambda_', 'noise_sigma', 'candidates', 'temperature', 'knots', ...)
    """
    _check_method(method)
    sig = inspect.signature(METHODS[method])
    keys = [n for n, p in sig.parameters.items() if p.kind is p.KEYWORD_ONLY and n != _ILQG]
    if _takes_ilqg_config(method) or any(p.kind is p.VAR_KEYWORD for p in sig.parameters.values()):
        keys += [k for k in ILQGParams._fields if k not in keys]
    return tuple(keys)


def factory_arguments(method: str, params: Mapping[str, Any]) -> dict[str, Any]:
    """The keyword arguments of ``method``'s factory for the flat settings ``params``.

    The one place a method's settings are checked against its keys: an unknown key
    raises ``TypeError`` naming the method and its valid keys (:func:`valid_keys`).
    For a factory that takes ``ilqg=ILQGParams(...)``, the flat iLQG keys
    (``ILQGParams``' fields) become that sub-config (over ``params["ilqg"]`` where
    given), checked by :func:`into_jax.ilqg.make_params`; the other keys pass as they are.

    Examples:
      >>> from into_jax.methods import factory_arguments
      >>> args = factory_arguments("into", {"num_samples": 8, "beta": 0.1, "mu_init": 1e-3})
      >>> sorted(args), args["ilqg"].mu_init
      (['beta', 'ilqg', 'num_samples'], 0.001)
      >>> factory_arguments("into", {"mu_int": 1e-3})
      Traceback (most recent call last):
      ...
      TypeError: into: unexpected hyperparameter 'mu_int'; valid: num_samples, ...
    """
    valid = valid_keys(method)  # checks the name
    routed = _takes_ilqg_config(method)
    unknown = sorted(set(params) - set(valid) - ({_ILQG} if routed else set()))
    if unknown:
        raise TypeError(
            f"{method}: unexpected hyperparameter {unknown[0]!r}; valid: {', '.join(valid)}"
        )
    _check_value_types(method, params)
    out = dict(params)
    if routed:
        flat = {k: out.pop(k) for k in ILQGParams._fields if k in out}
        if flat or out.get(_ILQG) is not None:
            out[_ILQG] = ilqg_config(out.get(_ILQG), flat)
    return out
