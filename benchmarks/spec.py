"""What ``into-bench`` runs: method labels, ``--set`` overrides, the run spec and its
fingerprint.

Layering (no import circles): :mod:`into_jax_benchmarks.spec` <- :mod:`into_jax_benchmarks.store` <-
:mod:`into_jax_benchmarks.runner` <- :mod:`into_jax_benchmarks.cli`. This module imports none of the
other three; it reads only the task and method registries (lazily, inside
functions, so that importing it does not import JAX).

Two syntaxes are parsed here, with one rule for their values (:func:`parse_value`):

* ``--set scope.key=VALUE`` (:func:`parse_sets`): ``scope`` is ``task`` or a method;
* method labels ``name[key=VALUE,...]`` (:func:`parse_method_spec`); a bare item
  without ``=`` names a preset (``into[paper]``).

The rule (:data:`VALUE_RULE`): a value is JSON (``0.2``, ``1e-3``, ``true``, ``null``,
``[0.1, 0.2]``, ``"schur"``); where it is not valid JSON but a bare word (a letter or
``_`` first, then letters, digits, ``_``, ``-``, ``.``), it is that word as a string
(``schur``, ``authors``). Anything else is an error naming the item, and so are
Python's ``True``, ``False`` and ``None`` (JSON writes ``true``, ``false``, ``null``).
So ``--set into.covariance=schur``, ``--set 'into.covariance="schur"'`` and
``into[covariance=schur]`` all give the string ``"schur"``.

A :class:`Pair` is one (task, method variant); :func:`pair_settings` is what the
manifest records for it, and :func:`fingerprint` of those settings is what a
``--resume`` must match. Errors in the user's input go through ``parser.error``
(exit status 2, one line naming the argument).
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import math
import re
from collections.abc import Sequence
from typing import Any


# --------------------------------------------------------------------------------------
# JSON
# --------------------------------------------------------------------------------------
def to_jsonable(value: Any) -> Any:
    """Converts numpy/jax values, tuples and non-finite floats to plain JSON values."""
    import numpy as np

    if isinstance(value, dict):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [to_jsonable(v) for v in value]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        v = float(value)
        return v if math.isfinite(v) else None
    if value is None or isinstance(value, str):
        return value
    if hasattr(value, "shape") and hasattr(value, "dtype"):  # numpy / jax arrays
        return to_jsonable(np.asarray(value).tolist())
    return repr(value)


def dumps(obj: Any, **kwargs: Any) -> str:
    return json.dumps(to_jsonable(obj), allow_nan=False, **kwargs)


# --------------------------------------------------------------------------------------
# Part file names
# --------------------------------------------------------------------------------------
def safe_name(label: str) -> str:
    return re.sub(r"[^A-Za-z0-9._=+\[\]-]", "_", label)


# File names may have 255 bytes; leave room for ".jsonl" and the temporary suffix
# ".<pid>.<hex>.tmp".
MAX_PART_STEM = 180


def part_stem(key: str) -> str:
    """``safe_name(key)``, or for a long key its first characters + ``~`` + a hash."""
    name = safe_name(key)
    if len(name) <= MAX_PART_STEM:
        return name
    digest = hashlib.sha256(key.encode()).hexdigest()[:16]
    return name[: MAX_PART_STEM - len(digest) - 1] + "~" + digest


# --------------------------------------------------------------------------------------
# Parsing: values, lists, --set, method labels
# --------------------------------------------------------------------------------------
VALUE_RULE = (
    'values are JSON (0.2, 1e-3, true, null, [0.1,0.2], "schur") or a bare word taken as '
    "a string (schur, authors)"
)
_BARE_WORD = re.compile(r"^[A-Za-z_][A-Za-z0-9_.\-]*$")
_PYTHON_WORDS = {"True": "true", "False": "false", "None": "null"}


def parse_value(raw: str) -> Any:
    """One ``--set`` or method-label value: JSON, else a bare word as a string.

    Raises:
      ValueError: ``raw`` is neither JSON nor a bare word, or is Python's ``True``,
        ``False`` or ``None`` (whose JSON spelling is ``true``, ``false``, ``null``).

    Examples:
      >>> parse_value("0.2"), parse_value("true"), parse_value("[1, 2]")
      (0.2, True, [1, 2])
      >>> parse_value("schur"), parse_value('"schur"'), parse_value("a-b.c")
      ('schur', 'schur', 'a-b.c')
      >>> parse_value("1 2")
      Traceback (most recent call last):
      ...
      ValueError: '1 2' is neither JSON nor a bare word; values are JSON (0.2, ...
    """
    raw = raw.strip()
    if raw in _PYTHON_WORDS:
        raise ValueError(f"{raw!r} is Python; write JSON's {_PYTHON_WORDS[raw]}")
    try:
        return json.loads(raw)
    except json.JSONDecodeError:
        if _BARE_WORD.match(raw):
            return raw
        raise ValueError(f"{raw!r} is neither JSON nor a bare word; {VALUE_RULE}") from None


def parse_list(
    parser: argparse.ArgumentParser,
    value: str,
    known: Sequence[str],
    what: str,
    flag: str | None = None,
    all_names: Sequence[str] | None = None,
):
    """``"a,b"`` or ``"all"`` -> names, in registry order for ``all``; an unknown or
    repeated name -> exit 2.

    ``flag`` is the option named in messages (default ``--<what>``); ``all_names`` what
    ``all`` stands for (default: every name ``known``).
    """
    flag = flag or f"--{what}"
    if value.strip() == "all":
        return list(known if all_names is None else all_names)
    names = [v.strip() for v in value.split(",") if v.strip()]
    if not names:
        parser.error(f"{flag}: no {what} given")
    bad = [n for n in names if n not in known]
    if bad:
        parser.error(
            f"{flag}: unknown {what[:-1]} {', '.join(map(repr, bad))}; known: {', '.join(known)}"
        )
    refuse_repeats(parser, flag, names)
    return names


def refuse_repeats(parser: argparse.ArgumentParser, flag: str, names: Sequence[str]) -> None:
    """Exit 2 naming the first name of ``names`` given more than once (each runs once)."""
    seen: set[str] = set()
    for name in names:
        if name in seen:
            parser.error(f"{flag}: {name!r} is given twice; give each once")
        seen.add(name)


def parse_sets(
    parser: argparse.ArgumentParser, items: Sequence[str] | None, method_names: Sequence[str]
) -> tuple[dict[str, Any], dict[str, dict[str, Any]]]:
    """``["into.lambda_=0.2", "task.costs=authors"]`` -> (task overrides, method overrides).

    Values follow :func:`parse_value`; a bad one exits 2 naming the item, and so does a
    ``scope.key`` given twice (even with the same value).
    """
    task_over: dict[str, Any] = {}
    method_over: dict[str, dict[str, Any]] = {}
    seen: dict[str, str] = {}
    for item in items or ():
        target, sep, raw = item.partition("=")
        scope, dot, key = target.strip().partition(".")
        scope, key = scope.strip(), key.strip()
        if not sep or not dot or not key:
            parser.error(f"--set {item!r}: expected method.key=value or task.key=value")
        name = f"{scope}.{key}"
        if name in seen:
            parser.error(
                f"--set {item!r}: {name} is already set by --set {seen[name]!r}; give each key once"
            )
        seen[name] = item
        if scope != "task" and scope not in method_names:
            parser.error(
                f"--set {item!r}: unknown scope {scope!r}; use 'task' or one of "
                f"{', '.join(method_names)}"
            )
        try:
            value = parse_value(raw)
        except ValueError as err:
            parser.error(f"--set {item!r}: value {err}")
        (task_over if scope == "task" else method_over.setdefault(scope, {}))[key] = value
    return task_over, method_over


def split_methods(text: str) -> list[str]:
    """Splits ``"into,into[k=0.5,beta=0.01]"`` on the commas outside brackets."""
    items, depth, cur = [], 0, ""
    for ch in text:
        depth += {"[": 1, "]": -1}.get(ch, 0)
        if ch == "," and depth == 0:
            items.append(cur)
            cur = ""
        else:
            cur += ch
    items.append(cur)
    return [i.strip() for i in items if i.strip()]


_BARE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


def parse_method_spec(parser, spec: str, known: Sequence[str]) -> tuple[str, dict[str, Any]]:
    """``"into[k=0.5,covariance=schur]"`` -> ``("into", {"k": 0.5, "covariance": "schur"})``.

    Values follow :func:`parse_value` (JSON, or a bare word as a string; a bad one exits
    2 naming the item). A bare item without ``=`` names a preset: ``into[paper]`` ->
    ``{"preset": "paper"}``. A key given twice (or two presets) exits 2.
    """
    m = re.fullmatch(r"([A-Za-z_][A-Za-z0-9_-]*)(?:\[(.*)\])?", spec)
    if not m:
        parser.error(f"--methods: cannot parse {spec!r}; expected NAME or NAME[key=value,...]")
    name, body = m.group(1), m.group(2)
    if name not in known:
        parser.error(f"--methods: unknown method {name!r}; known: {', '.join(known)}")
    overrides: dict[str, Any] = {}
    for item in split_methods(body or ""):
        key, sep, raw = item.partition("=")
        key = key.strip()
        twice = "preset" if not sep else key
        if twice in overrides:
            parser.error(
                f"--methods {spec!r}: {twice} is given twice; give each key (and at most one "
                "preset) once"
            )
        if not sep and _BARE.match(key):
            # A bare word names a preset: into[paper], into[recommended].
            from into_jax import methods

            if key not in methods.presets(name):
                parser.error(
                    f"--methods {spec!r}: unknown preset {key!r} of {name}; "
                    f"known: {', '.join(methods.presets(name))}"
                )
            overrides["preset"] = key
            continue
        if not sep or not key:
            parser.error(f"--methods {spec!r}: expected key=value, got {item!r}")
        ref = _REF.fullmatch(raw.strip())
        if ref:  # key=@METHOD: that method's value of the key on each task
            if ref.group(1) not in known:
                parser.error(
                    f"--methods {spec!r}: {key}={raw.strip()} names no method; "
                    f"known: {', '.join(known)}"
                )
            overrides[key] = MethodRef(ref.group(1))
            continue
        try:
            overrides[key] = parse_value(raw)
        except ValueError as err:
            parser.error(f"--methods {spec!r}: value of {key}: {err}")
    return name, overrides


# --------------------------------------------------------------------------------------
# The run spec
# --------------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class Pair:
    """One (task, method variant): all its seeds run as one compiled program."""

    task: str
    method: str
    label: str
    overrides: dict  # controller hyperparameter overrides
    task_overrides: dict

    @property
    def key(self) -> str:
        return f"{self.task}__{self.label}"

    @property
    def part_name(self) -> str:
        return part_stem(self.key) + ".jsonl"


@dataclasses.dataclass(frozen=True)
class MethodRef:
    """A method-label value ``@NAME``: method ``NAME``'s value of the same key on each
    task (e.g. ``ps[num_samples=@into]``: PS with InTO's sample count)."""

    method: str


_REF = re.compile(r"@([A-Za-z_][A-Za-z0-9_-]*)")


def method_pairs(parser, task_names, specs, task_over, method_over) -> list[Pair]:
    """Pairs for ``task_names`` x method ``specs``; ``--set`` applies below the spec's own.

    A value ``@NAME`` (:class:`MethodRef`) becomes method ``NAME``'s setting of that
    key on each task (its default preset and ``--set``), so that a label such as
    ``ps[use_ilqg=true,num_samples=@into]`` is one row of several tasks."""
    from into_jax import methods

    parsed = [(spec, *parse_method_spec(parser, spec, methods.names())) for spec in specs]
    built: dict[str, Any] = {}
    pairs = []
    for t in task_names:
        for spec, name, own in parsed:
            own = dict(own)
            for key, value in own.items():
                if isinstance(value, MethodRef):
                    own[key] = _resolve(parser, spec, t, task_over, method_over, key, value, built)
            label = spec.replace(" ", "")
            pairs.append(
                Pair(t, name, label, {**method_over.get(name, {}), **own}, dict(task_over))
            )
    return pairs


def _resolve(parser, spec, task_name, task_over, method_over, key, ref: MethodRef, built):
    """The value ``ref`` stands for in ``spec`` on the task ``task_name``."""
    from into_jax import methods
    from into_jax import tasks as task_registry

    if task_name not in built:
        try:
            built[task_name] = task_registry.get(task_name, **task_over)
        except (ValueError, TypeError) as err:
            parser.error(f"{task_name}: {err}")
    over = method_over.get(ref.method, {})
    values = methods.hyperparameters(ref.method, built[task_name], **over)
    if key not in values:
        parser.error(
            f"--methods {spec!r}: {key}=@{ref.method}: {ref.method} has no {key!r} on {task_name}"
        )
    return values[key]


# Settings added after results were committed: at their default they are left out of
# the recorded settings, so that the folders recorded before them keep their
# fingerprints (and ``--resume`` on them still finds their pairs done). Set to any
# value explicitly, they are recorded as usual.
ADDED_LATER: dict[str, Any] = {
    "line_search": "parallel",
    "derivatives": "jacfwd",
    "fd_eps": 1e-3,
    "box_qp_unroll": "auto",  # iLQG's box QP compiled as a loop or unrolled (same plans)
    "mu_ladder": 1,  # iLQG's mu retries one after another or batched (same plans)
    "reuse_nominal": True,  # the iLQG controller's speed switch (results the same)
    # iLQG's budget from a zero plan: 1, the authors' and every earlier run's (the
    # paper's tasks' rows keep it); the library's default converges that cold start.
    "cold_iterations": 1,
    # The weights' options beyond the paper (into, mppi) and ps's iLQG candidate.
    "temperature": "raw",
    "beta_rule": "fixed",
    "kl_ratio": 1.0,
    "beta_ess_target": None,
    "proposal_share": 0.0,
    "polish": False,
    "use_ilqg": False,
    # The samplers' and CEM's plans over spline knots (None: a control at every step).
    "knots": None,
    "interpolation": "cubic",
}


def method_defaults(method: str) -> dict[str, Any]:
    """The defaults a method's factory fills in for what ``methods.hyperparameters``
    leaves unset: its keyword defaults (e.g. InTO's ``k``, ``covariance``) and, for
    the methods that run iLQG, :class:`into_jax.ilqg.ILQGParams`' defaults (less
    :data:`ADDED_LATER`)."""
    from into_jax import methods
    from into_jax.ilqg import ILQGParams

    valid = methods.valid_keys(method)  # checks the name
    own = methods.METHODS[method].__kwdefaults__ or {}
    out = {k: v for k, v in own.items() if k in valid}
    if all(k in valid for k in ILQGParams._fields):
        out.update(ILQGParams._field_defaults)
    for key, default in ADDED_LATER.items():
        if out.get(key, default) == default:
            out.pop(key, None)
    return out


def effective_hyperparameters(method: str, task, overrides: dict) -> dict[str, Any]:
    """``methods.hyperparameters`` (the task's defaults and the overrides), filled in
    with :func:`method_defaults`: every setting the controller runs with, less the
    :data:`ADDED_LATER` settings at their defaults that no override names (a preset's
    paper value of a later setting, e.g. ``into[paper]``'s ``proposal_share = 0``, is
    not recorded either)."""
    from into_jax import methods

    eff = {**method_defaults(method), **methods.hyperparameters(method, task, **overrides)}
    for key, default in ADDED_LATER.items():
        if key in eff and key not in overrides and eff[key] == default:
            del eff[key]
    return eff


def pair_settings(pair: Pair, task, seeds: Sequence[int]) -> dict[str, Any]:
    """What the manifest records for a pair (and what ``--resume`` must match)."""
    from into_jax import methods
    from into_jax import tasks as task_registry

    # The settings table's rows of the task are recorded as "defaults", where the task
    # configs held them before tasks/settings.py (so fingerprints stay the same); a
    # task override "defaults" replaces them, as it did then.
    rows = {m: s for (t, m), s in methods.SETTINGS.items() if t == pair.task}
    config = {
        "defaults": rows,
        **task_registry.default_config(pair.task),
        **pair.task_overrides,
    }
    return to_jsonable(
        dict(
            task=pair.task,
            method=pair.method,
            label=pair.label,
            overrides=pair.overrides,
            task_overrides=pair.task_overrides,
            hyperparameters=methods.hyperparameters(pair.method, task, **pair.overrides),
            effective_hyperparameters=effective_hyperparameters(pair.method, task, pair.overrides),
            task_config=config,
            seeds=list(seeds),
            episode_steps=task.episode_steps,
            horizon=task.horizon,
            dt=task.dt,
        )
    )


def fingerprint(settings: dict[str, Any]) -> str:
    return hashlib.sha256(dumps(settings, sort_keys=True).encode()).hexdigest()[:16]


# --------------------------------------------------------------------------------------
# The ablation design
# --------------------------------------------------------------------------------------
def _fmt(v: float) -> str:
    return json.dumps(float(v)) if v != int(v) else json.dumps(float(v)).rstrip("0").rstrip(".")


def ablation_specs(task, methods, base: dict[str, Any]) -> list[str]:
    """InTO variants: sample_around, covariance, k in {0, 0.5, 1}, beta x {0.1, 1, 10}.

    ``methods`` is the method registry (:mod:`into_jax.methods`), passed in by the
    caller."""
    hyper = {**method_defaults("into"), **methods.hyperparameters("into", task, **base)}
    variants: list[tuple[str, dict]] = [("into", {})]
    for key, values in (("sample_around", ("previous", "ilqg")), ("covariance", ("quu", "schur"))):
        variants += [(f"into[{key}={v}]", {key: v}) for v in values]
    variants += [(f"into[k={_fmt(k)}]", {"k": k}) for k in (0.0, 0.5, 1.0)]
    beta = hyper.get("beta")
    if isinstance(beta, (int, float)) and not isinstance(beta, bool):
        variants += [
            (f"into[beta={float(beta) * f:.3g}]", {"beta": float(f"{float(beta) * f:.3g}")})
            for f in (0.1, 1.0, 10.0)
        ]
    specs, seen = [], []
    for label, extra in variants:  # drop variants equal to the baseline (or each other)
        full = {**hyper, **extra}
        if full not in seen:
            seen.append(full)
            specs.append(label)
    return specs


# --------------------------------------------------------------------------------------
# Bounds checked before anything is compiled
# --------------------------------------------------------------------------------------
# Seeds become uint32 PRNG keys (into_jax.mpc.seed_inputs).
SEED_MAX = 2**32 - 1


def memory_terms(
    task, hyperparameters: dict[str, Any], seeds_per_device: int, episode_steps: int | None = None
) -> tuple[int, int]:
    """Rough lower bounds, in bytes, of the device memory one pair's episode program
    needs, as ``(samples, episodes)``: one sampled trajectory per sample and seed, and
    each seed's recorded episode, in float32::

        samples  = seeds x 4 x K x T x (nx + nu + nf)
        episodes = seeds x 4 x E x (nx + nu + 1)

    with ``K = num_samples`` (1 for a method without samples), ``T`` the horizon,
    ``nf`` the task's contact features and ``E`` the episode budget (default
    ``task.episode_steps``; the states, controls and costs of every step). A compiled
    program holds more (the rollouts' intermediates, iLQG's derivatives): the bound
    is meant to refuse only sizes that cannot fit, never a run that would.
    """
    k = hyperparameters.get("num_samples")
    k = k if isinstance(k, int) and not isinstance(k, bool) and k > 0 else 1
    nf = int(math.prod(getattr(task, "feature_shape", (0,))))
    e = int(task.episode_steps if episode_steps is None else episode_steps)
    seeds = int(seeds_per_device)
    samples = seeds * 4 * k * int(task.horizon) * (int(task.nx) + int(task.nu) + nf)
    return samples, seeds * 4 * e * (int(task.nx) + int(task.nu) + 1)


def memory_estimate(
    task, hyperparameters: dict[str, Any], seeds_per_device: int, episode_steps: int | None = None
) -> int:
    """The sum of :func:`memory_terms`: a lower bound, in bytes, of one pair's program."""
    return sum(memory_terms(task, hyperparameters, seeds_per_device, episode_steps))


def memory_problem(
    task,
    hyperparameters: dict[str, Any],
    seeds_per_device: int,
    device,
    episode_steps: int | None = None,
) -> str | None:
    """Why the program cannot fit ``device``'s memory (:func:`device_memory`), naming
    the setting to lower and the bytes needed; ``None`` where it may fit (or the
    memory is unknown)."""
    limit, where = device_memory(device)
    samples, episodes = memory_terms(task, hyperparameters, seeds_per_device, episode_steps)
    if limit is None or samples + episodes <= limit:
        return None
    k = hyperparameters.get("num_samples")
    e = task.episode_steps if episode_steps is None else episode_steps
    if samples >= episodes:
        what = f"num_samples={k} (with {seeds_per_device} seeds per device)"
        formula = (
            f"samples: seeds x 4 bytes x K x T x (nx + nu + nf) = {seeds_per_device} x 4 x "
            f"{k} x {task.horizon} x {task.nx + task.nu + int(math.prod(task.feature_shape))}"
        )
        fix = "lower num_samples or the seeds"
    else:
        what = f"an episode budget of {e} steps (with {seeds_per_device} seeds per device)"
        formula = (
            f"episodes: seeds x 4 bytes x E x (nx + nu + 1) = {seeds_per_device} x 4 x {e} x "
            f"{task.nx + task.nu + 1}"
        )
        fix = "lower the episode budget or the seeds"
    return (
        f"{what} needs at least {format_bytes(samples + episodes)} ({samples + episodes} bytes; "
        f"{formula}), more than the {format_bytes(limit)} of {where}; {fix}"
    )


def host_memory() -> int | None:
    """The host's physical memory in bytes (``None`` where unknown)."""
    import os

    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (AttributeError, ValueError, OSError):
        return None


def device_memory(device) -> tuple[int | None, str]:
    """``(bytes, what)``: the memory JAX reports for ``device`` (``bytes_limit``), else
    the host's physical memory (:func:`host_memory`); ``(None, ...)`` where neither is
    known."""
    try:
        stats = device.memory_stats()
    except Exception:  # noqa: BLE001 - backends without memory statistics raise
        stats = None
    if stats and stats.get("bytes_limit"):
        return int(stats["bytes_limit"]), f"{device.device_kind} ({device})"
    return host_memory(), "the host's memory"


def format_bytes(n: float) -> str:
    """``1.5e12`` -> ``"1.5 TB"`` (powers of 1000)."""
    for unit in ("B", "kB", "MB", "GB", "TB", "PB"):
        if abs(n) < 1000 or unit == "PB":
            return f"{n:.3g} {unit}"
        n /= 1000
    raise AssertionError("unreachable")
