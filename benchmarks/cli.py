"""``into-bench``: run the paper's evaluation (Table I) and report it.

Subcommands::

    into-bench quick  [--out DIR] [--tasks T1,T2] [--seeds N]
    into-bench run    --tasks T1,T2|all --methods into,mppi,naive,ilqg|all --seeds N
                      (``all``: the paper's four, then into-adaptive, ps, cem, gradshoot)
                      --out DIR [--episode-steps N] [--set key=value ...] [--resume]
                      [--devices N]   (seeds split over N devices; default all)
    into-bench table  DIR [--out FILE.md]
    into-bench plot   DIR [--out PLOTDIR]
    into-bench video  --task T --method M --seed S --out FILE.mp4 [--steps N]
    into-bench ablate --task T --seeds N --out DIR

Output of ``run`` (and ``quick``, ``ablate``) in ``DIR``:

* ``parts/<task>__<label>.jsonl`` -- one file per finished (task, method), written
  atomically (``.tmp`` then ``os.replace``) as soon as that pair finishes;
* ``results.jsonl`` -- all parts in ``DIR/parts`` concatenated (sorted by file
  name), rebuilt atomically after every pair; one JSON object per episode. A later
  ``--resume`` run with more tasks or methods adds its parts to the same folder;
  ``--overwrite`` starts the folder over;
* ``manifest.json`` -- versions, devices, git commit, command lines, the label, and
  per pair the full hyperparameters and task config.

Per-episode record fields: ``task``, ``method`` (registry name), ``label`` (the
method plus any ablation, e.g. ``into[k=0.5]``), ``seed``, ``cost`` (total running
cost until completion), ``success``, ``steps`` (control steps until completion or
the budget), ``guard_steps``, ``plant_nonfinite``, ``failed`` (the task's failure
criterion ended the episode; ``null`` where the library has none),
``episode_steps`` (the budget), ``planning_time_s``, ``batch_time_s``,
``compile_time_s``, ``median_step_time_s``, ``step_compile_time_s``, ``num_samples``,
``num_devices`` (devices the seeds were split over)
and, for the first seed of each pair only, ``cost_curve`` (the running cost of each
executed step, ``steps`` values).

Timing definitions. All seeds of one pair run as one compiled program
(``jax.jit(vmap(run_episode))``). ``compile_time_s`` is the wall time of
``.lower(...).compile()`` (a hit of JAX's persistent compilation cache makes it
small). ``batch_time_s`` is the wall time of the compiled call until
``block_until_ready``. Under ``vmap`` the while loop runs until the slowest seed is
done, so an episode's ``planning_time_s = batch_time_s * steps / max(steps)`` over
the batch: the batch's time per loop iteration times the episode's own step count.
``median_step_time_s`` is the median wall time of one jitted, unbatched MPC step
(:func:`into_jax.mpc.make_mpc_step`) over ``--step-timing-calls`` calls (default 20)
after a warm-up call, following seed 0's closed loop (0 disables it: ``null``).

Concurrency and interruption. ``run`` (``quick``, ``ablate``) locks ``DIR`` for the
whole run (``fcntl.flock`` on ``DIR/.into-bench.lock``, which holds the owner's pid)
before it builds any task: a second run into the same folder exits with status 2
and "DIR is in use by pid N". Temporary files carry the writer's pid and a random
suffix (``NAME.<pid>.<hex>.tmp``); a run's start removes only those whose process is
gone. A corrupt ``manifest.json`` is kept beside the new one as
``manifest.json.corrupt-<time>`` (with a message), never dropped silently.
Ctrl-C (SIGINT) during an XLA compile takes effect only when the compile returns
(often tens of seconds on a CPU): Python handles the signal between bytecodes, and
the compile is one call into XLA. Finished pairs are on disk; ``--resume`` continues.

Part files are named ``<task>__<label>.jsonl`` (characters outside
``[A-Za-z0-9._=+[]-]`` become ``_``); a name longer than 180 characters is cut and
ends in ``~<hash>`` of the full key (the records inside carry the label).

``--set`` takes ``method.key=value`` (a controller hyperparameter, e.g.
``into.lambda_=0.2``) or ``task.key=value`` (a task override, e.g.
``task.horizon=10``); values are JSON (``json.loads``; strings need quotes:
``--set 'into.covariance="schur"'``). Settings are checked by building every task
and controller before anything runs; a bad one exits with status 2.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import hashlib
import json
import math
import os
import re
import secrets
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

METHOD_ORDER = ("into", "mppi", "naive", "ilqg")
DEFAULT_CACHE = os.path.join("~", ".cache", "into_jax", "jax")


class InjectedFailure(RuntimeError):
    """Raised by the hidden ``--_fail-after N`` flag (used by the resume tests)."""


# --------------------------------------------------------------------------------------
# Small helpers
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


def tmp_name(path: Path) -> Path:
    """A temporary name beside ``path``, unique to this process and call."""
    return path.with_name(f"{path.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp")


def atomic_write(path: Path, text: str) -> None:
    """Writes ``path`` via a unique ``path.<pid>.<hex>.tmp`` + ``os.replace``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = tmp_name(path)
    try:
        with open(tmp, "w", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


_TMP = re.compile(r"\.(\d+)\.[0-9a-f]+\.tmp$")


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's live process
        return True
    return True


def remove_stale_tmp(folder: Path) -> None:
    """Removes ``*.<pid>.<hex>.tmp`` files of this process or of processes that are gone
    (never another live writer's)."""
    for tmp in folder.glob("*.tmp") if folder.is_dir() else ():
        m = _TMP.search(tmp.name)
        if m and (int(m.group(1)) == os.getpid() or not _pid_alive(int(m.group(1)))):
            tmp.unlink(missing_ok=True)


class JsonlError(ValueError):
    """A line of a JSON Lines file that does not parse, or is not a JSON object."""

    def __init__(self, path: Path, lineno: int, msg: str):
        super().__init__(f"{path}: line {lineno}: {msg}")
        self.path, self.lineno, self.msg = path, lineno, msg


def read_jsonl(path: Path) -> list[dict]:
    """One JSON object per non-blank line; ``JsonlError`` names the file's line number."""
    return [rec for _, rec in read_jsonl_numbered(path)]


def read_jsonl_numbered(path: Path) -> list[tuple[int, dict]]:
    """``[(line number, object)]`` of the non-blank lines of a JSON Lines file."""
    out = []
    with open(path, encoding="utf-8") as f:
        for lineno, line in enumerate(f, start=1):
            if not line.strip():
                continue
            try:
                rec = json.loads(line)
            except json.JSONDecodeError as err:
                raise JsonlError(
                    path, lineno, f"not JSON ({err.msg}, column {err.colno})"
                ) from None
            if not isinstance(rec, dict):
                raise JsonlError(path, lineno, f"expected a JSON object, got {type(rec).__name__}")
            out.append((lineno, rec))
    return out


# Fields of a result record that the reports read, and their JSON types (None allowed
# for all but task and method).
_NUM = (int, float)
RECORD_FIELDS: dict[str, tuple[type, ...]] = {
    "task": (str,),
    "method": (str,),
    "label": (str,),
    "seed": (int,),
    "success": (bool,),
    "steps": (int,),
    "guard_steps": (int,),
    "num_samples": (int,),
    "episode_steps": (int,),
    "cost": _NUM,
    "planning_time_s": _NUM,
    "median_step_time_s": _NUM,
    "compile_time_s": _NUM,
    "dt": _NUM,
    "cost_curve": (list,),
    "costs": (str,),
}


def check_record(rec: dict) -> str | None:
    """Why ``rec`` is not a result record the reports can read (``None`` if it is)."""
    for field in ("task", "method"):
        if not isinstance(rec.get(field), str):
            return f"missing or non-string {field!r}"
    for field, types in RECORD_FIELDS.items():
        v = rec.get(field)
        if v is None:
            continue
        if isinstance(v, bool) and bool not in types:
            return f"{field!r} must be {' or '.join(t.__name__ for t in types)}, got a boolean"
        if not isinstance(v, types):
            return f"{field!r} must be {' or '.join(t.__name__ for t in types)}, got {v!r:.40}"
    curve = rec.get("cost_curve") or []
    if any(c is not None and (isinstance(c, bool) or not isinstance(c, _NUM)) for c in curve):
        return "'cost_curve' must be a list of numbers"
    return None


def setup_compilation_cache(quiet: bool = False) -> str:
    """Enables JAX's persistent compilation cache; returns (and prints) its folder."""
    import jax

    path = os.path.expanduser(os.environ.get("INTO_JAX_CACHE_DIR") or DEFAULT_CACHE)
    os.makedirs(path, exist_ok=True)
    if jax.config.jax_compilation_cache_dir != path:
        jax.config.update("jax_compilation_cache_dir", path)
    if not quiet:
        print(f"JAX compilation cache: {path} (set INTO_JAX_CACHE_DIR to move it)", file=sys.stderr)
    return path


def git_commit() -> str | None:
    root = Path(__file__).resolve().parent.parent
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, timeout=10
        )
    except (OSError, subprocess.SubprocessError):
        return None
    if out.returncode != 0:
        return None
    return out.stdout.strip() or None


def versions() -> dict[str, str | None]:
    from importlib import metadata

    out: dict[str, str | None] = {"python": sys.version.split()[0]}
    for pkg in ("jax", "jaxlib", "mujoco", "mujoco-mjx", "numpy"):
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            out[pkg] = None
    return out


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
# Argument parsing
# --------------------------------------------------------------------------------------
def parse_list(
    parser: argparse.ArgumentParser,
    value: str,
    known: Sequence[str],
    what: str,
    flag: str | None = None,
):
    """``"a,b"`` or ``"all"`` -> names, in registry order for ``all``; unknown -> exit 2.

    ``flag`` is the option named in messages (default ``--<what>``).
    """
    flag = flag or f"--{what}"
    if value.strip() == "all":
        return list(known)
    names = [v.strip() for v in value.split(",") if v.strip()]
    if not names:
        parser.error(f"{flag}: no {what} given")
    bad = [n for n in names if n not in known]
    if bad:
        parser.error(
            f"{flag}: unknown {what[:-1]} {', '.join(map(repr, bad))}; known: {', '.join(known)}"
        )
    return list(dict.fromkeys(names))


def parse_sets(
    parser: argparse.ArgumentParser, items: Sequence[str] | None, method_names: Sequence[str]
) -> tuple[dict[str, Any], dict[str, dict[str, Any]]]:
    """``["into.lambda_=0.2", "task.horizon=10"]`` -> (task overrides, method overrides)."""
    task_over: dict[str, Any] = {}
    method_over: dict[str, dict[str, Any]] = {}
    for item in items or ():
        target, sep, raw = item.partition("=")
        scope, dot, key = target.strip().partition(".")
        if not sep or not dot or not key:
            parser.error(f"--set {item!r}: expected method.key=value or task.key=value")
        if scope != "task" and scope not in method_names:
            parser.error(
                f"--set {item!r}: unknown scope {scope!r}; use 'task' or one of "
                f"{', '.join(method_names)}"
            )
        try:
            value = json.loads(raw)
        except json.JSONDecodeError as err:
            parser.error(
                f"--set {item!r}: value {raw!r} is not JSON ({err.msg}); numbers as 0.2, "
                "booleans as true/false, strings quoted: --set 'into.covariance=\"schur\"'"
            )
        (task_over if scope == "task" else method_over.setdefault(scope, {}))[key] = value
    return task_over, method_over


def positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got {value}")
    return value


def nonneg_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be an integer >= 0, got {value}")
    return value


# --------------------------------------------------------------------------------------
# The run machinery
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


_BUILT: dict[str, tuple[Any, Any]] = {}


def build(pair: Pair):
    """``(task, controller)``; raises the library's ``ValueError``/``TypeError``.

    Built once per process and settings (building a task traces an MJX step).
    """
    import tasks as task_registry
    from into_jax import methods

    key = dumps([pair.task, pair.method, pair.overrides, pair.task_overrides], sort_keys=True)
    if key not in _BUILT:
        task = task_registry.get(pair.task, **pair.task_overrides)
        _BUILT[key] = (task, methods.make_controller(pair.method, task, **pair.overrides))
    return _BUILT[key]


def pair_settings(pair: Pair, task, seeds: Sequence[int]) -> dict[str, Any]:
    """What the manifest records for a pair (and what ``--resume`` must match)."""
    import tasks as task_registry
    from into_jax import methods

    config = {**task_registry.default_config(pair.task), **pair.task_overrides}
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


def effective_hyperparameters(method: str, task, overrides: dict) -> dict[str, Any] | None:
    """The task's defaults and overrides, filled in with the functions' own defaults.

    ``methods.hyperparameters`` holds only what the task and the overrides set; here
    the keyword defaults of the method's function (e.g. InTO's ``k``, ``covariance``)
    and of iLQG's ``make_params`` complete it. Best effort: ``None`` if unavailable.
    """
    import inspect

    from into_jax import methods

    try:
        fn = methods.METHODS[method]
        from into_jax.ilqg import make_params

        out: dict[str, Any] = {}
        sig = inspect.signature(fn)
        takes_ilqg = method == "ilqg" or any(
            p.kind is p.VAR_KEYWORD for p in sig.parameters.values()
        )
        for name, p in sig.parameters.items():
            if name != "task" and p.kind is p.KEYWORD_ONLY and p.default is not p.empty:
                out[name] = p.default
        if takes_ilqg:
            for name, p in inspect.signature(make_params).parameters.items():
                if p.default is not p.empty:
                    out[name] = p.default
        return {**out, **methods.hyperparameters(method, task, **overrides)}
    except Exception:  # noqa: BLE001 - informative only
        return None


def fingerprint(settings: dict[str, Any]) -> str:
    return hashlib.sha256(dumps(settings, sort_keys=True).encode()).hexdigest()[:16]


def validate_pairs(parser, pairs: Sequence[Pair], seeds: Sequence[int]) -> dict[str, dict]:
    """Builds every task and controller once; a bad setting exits 2 with its message."""
    settings = {}
    for pair in pairs:
        try:
            task, _ = build(pair)
        except (ValueError, TypeError) as err:
            parser.error(f"{pair.task} / {pair.label}: {err}")
        settings[pair.key] = pair_settings(pair, task, seeds)
    names = [p.part_name for p in pairs]
    if len(set(names)) != len(names):
        parser.error("two (task, method) pairs map to the same part file name")
    return settings


# Compiled programs of this process, keyed by the pair's settings (without the seed
# values), the number of seeds and the device: repeated runs in one process (tests,
# ``--resume`` after a failure caught in-process) reuse them instead of re-tracing MJX,
# which costs far more than XLA's compile (and is not covered by the persistent cache).
_PROGRAMS: dict[tuple, tuple[Any, float]] = {}
_STEPS: dict[tuple, tuple[Any, float]] = {}


def _program_key(settings: dict, n_seeds: int, device: Any, n_devices: int = 1) -> tuple:
    return (fingerprint({**settings, "seeds": None}), n_seeds, str(device), n_devices)


def time_mpc_step(step, controller, x0, key, calls: int) -> float:
    """Median wall time of ``calls`` calls of the jitted MPC ``step`` (after warm-up)."""
    import jax
    import numpy as np

    keys = jax.random.split(key, calls + 1)
    out = jax.block_until_ready(step(controller.init(), x0, keys[0]))  # warm-up
    _, state, _, x = out
    times = []
    for i in range(calls):
        t0 = time.perf_counter()
        out = jax.block_until_ready(step(state, x, keys[i + 1]))
        times.append(time.perf_counter() - t0)
        _, state, _, x = out
    return float(np.median(times))


def run_pair(
    pair: Pair,
    seeds: Sequence[int],
    settings: dict,
    step_calls: int,
    device: Any = None,
    devices: Sequence[Any] | None = None,
) -> list[dict]:
    """Runs all seeds of ``pair`` as one compiled program; one record per episode.

    With several ``devices`` the seeds are split over them
    (:func:`into_jax.sharding.run_episodes_sharded`); one device runs ``run_episodes``.
    """
    import jax
    import numpy as np

    from into_jax import mpc
    from into_jax.sharding import run_episodes_sharded

    task, controller = build(pair)
    num_steps = task.episode_steps
    x0s, keys = mpc.seed_inputs(task, list(seeds))
    devices = list(devices) if devices else [device if device is not None else jax.devices()[0]]
    n_dev = len(devices)
    pkey = _program_key(settings, len(seeds), device, n_dev)
    reused = pkey in _PROGRAMS
    if not reused:
        fn = jax.jit(
            lambda x0s, keys: run_episodes_sharded(
                task, controller, x0s, keys, num_steps, devices=devices
            )
        )
        t0 = time.perf_counter()
        compiled = fn.lower(x0s, keys).compile()
        _PROGRAMS[pkey] = (compiled, time.perf_counter() - t0)
    compiled, compile_s = _PROGRAMS[pkey]
    t0 = time.perf_counter()
    result = jax.block_until_ready(compiled(x0s, keys))
    batch_s = time.perf_counter() - t0
    result = jax.device_get(result)

    median_step = step_compile = None
    if step_calls > 0:
        skey = _program_key(settings, 1, device)
        if skey not in _STEPS:
            step = mpc.make_mpc_step(task, controller)
            t0 = time.perf_counter()
            jax.block_until_ready(step(controller.init(), x0s[0], keys[0]))
            _STEPS[skey] = (step, time.perf_counter() - t0)
        step, step_compile = _STEPS[skey]
        median_step = time_mpc_step(step, controller, x0s[0], keys[0], step_calls)

    steps = np.asarray(result.steps)
    max_steps = max(int(steps.max()), 1)
    hyper = settings["hyperparameters"]
    fp = fingerprint(settings)
    records = []
    for i, seed in enumerate(seeds):
        n = int(steps[i])
        rec = dict(
            task=pair.task,
            method=pair.method,
            label=pair.label,
            seed=int(seed),
            cost=float(result.total_cost[i]),
            success=bool(result.success[i]),
            steps=n,
            guard_steps=int(result.guard_steps[i]),
            plant_nonfinite=bool(result.plant_nonfinite[i]),
            failed=bool(result.failed[i]) if hasattr(result, "failed") else None,
            **weight_diagnostics(result.diagnostics, i, n),
            episode_steps=int(num_steps),
            horizon=int(task.horizon),
            dt=float(task.dt),
            num_samples=hyper.get("num_samples"),
            costs=getattr(task, "costs", None),
            planning_time_s=batch_s * n / max_steps,
            batch_time_s=batch_s,
            num_seeds_in_batch=len(seeds),
            compile_time_s=compile_s,
            compile_reused=reused,
            num_devices=n_dev,
            median_step_time_s=median_step,
            step_compile_time_s=step_compile,
            settings_fingerprint=fp,
        )
        if i == 0:
            rec["cost_curve"] = [float(c) for c in np.asarray(result.costs[i][:n])]
        records.append(rec)
    return records


def weight_diagnostics(diag, i: int, n: int) -> dict[str, float | None]:
    """Episode ``i``'s weight diagnostics over its ``n`` executed steps (None for a
    controller without weights): the fraction of greedy steps (the cheapest sample
    got the largest weight), the median ESS, and the medians of log10 of the spread
    of ``S/lambda`` and of the KL terms over the samples."""
    import numpy as np

    ess = np.asarray(diag.ess[i][:n], np.float64)
    if n == 0 or not np.any(np.isfinite(ess)):
        keys = ("greedy_frac", "ess_median", "log10_cost_range", "log10_prior_range")
        return dict.fromkeys(keys)

    def log10_median(values):
        v = np.asarray(values[i][:n], np.float64)
        v = v[np.isfinite(v)]
        return float(np.median(np.log10(np.maximum(v, 1e-30)))) if v.size else None

    return dict(
        greedy_frac=float(np.mean(np.asarray(diag.greedy[i][:n]))),
        ess_median=float(np.nanmedian(ess)),
        log10_cost_range=log10_median(diag.cost_range),
        log10_prior_range=log10_median(diag.prior_range),
    )


def rebuild_results(out: Path) -> int:
    """``results.jsonl`` = all finished parts (sorted by name), written atomically."""
    parts = sorted((out / "parts").glob("*.jsonl"))
    text = "".join(p.read_text(encoding="utf-8") for p in parts)
    atomic_write(out / "results.jsonl", text)
    return sum(1 for line in text.splitlines() if line.strip())


def default_label() -> str:
    import jax

    return "gpu" if jax.default_backend() in ("gpu", "cuda", "rocm") else jax.default_backend()


def write_manifest(out: Path, args, pairs_settings: dict, argv: Sequence[str], cache: str):
    import jax

    path = out / "manifest.json"
    old: dict[str, Any] = {}
    if path.exists():
        try:
            old = json.loads(path.read_text(encoding="utf-8"))
            problem = None if isinstance(old, dict) else f"a JSON {type(old).__name__}"
        except (json.JSONDecodeError, UnicodeDecodeError) as err:
            problem = f"not JSON ({err})"
        if problem is not None:
            kept = path.with_name(f"manifest.json.corrupt-{time.strftime('%Y%m%d-%H%M%S')}")
            os.replace(path, kept)
            print(
                f"into-bench: {path} is {problem}; kept it as {kept} and started a new "
                "manifest (its earlier command history is in the kept file)",
                file=sys.stderr,
            )
            old = {}
    command = "into-bench " + " ".join(argv)
    manifest = dict(
        label=args.label or default_label(),
        command=command,
        commands=[*old.get("commands", []), command],
        created=old.get("created") or time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        updated=time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        versions=versions(),
        backend=jax.default_backend(),
        devices=[str(d) for d in jax.devices()],
        device_kind=jax.devices()[0].device_kind,
        num_devices_used=args.devices,
        devices_used=[str(d) for d in getattr(args, "device_list", [])],
        git_commit=git_commit(),
        compilation_cache_dir=cache,
        seeds=list(args.seed_list),
        step_timing_calls=args.step_timing_calls,
        pairs={**old.get("pairs", {}), **pairs_settings},
    )
    atomic_write(path, dumps(manifest, indent=2, sort_keys=True) + "\n")


def execute(parser, args, pairs: Sequence[Pair], argv: Sequence[str]) -> list[dict]:
    """Validates, runs the unfinished pairs (each part written as it finishes), reports."""
    import jax
    from tqdm import tqdm

    platform = getattr(args.device, "platform", None)
    available = jax.devices(platform) if platform else jax.devices()
    if args.devices is not None and not 1 <= args.devices <= len(available):
        parser.error(f"--devices: must be in 1..{len(available)}, got {args.devices}")
    # All devices of the chosen platform by default; a given device comes first.
    ordered = [args.device, *[d for d in available if d != args.device]]
    args.device_list = ordered[: args.devices or len(available)]
    args.devices = len(args.device_list)
    seeds = args.seed_list
    settings = validate_pairs(parser, pairs, seeds)
    out = Path(args.out)
    parts = out / "parts"
    done: set[str] = set()
    if parts.exists():
        existing = {p.name for p in parts.glob("*.jsonl")}
        if existing and not (args.resume or args.overwrite):
            parser.error(
                f"--out {out}: already holds results; pass --resume to continue it or "
                "--overwrite to start over"
            )
        if args.overwrite:
            for name in existing:
                (parts / name).unlink()
            for name in ("manifest.json", "results.jsonl"):
                (out / name).unlink(missing_ok=True)
        for pair in pairs:
            if args.resume and pair.part_name in existing:
                try:
                    recs = read_jsonl(parts / pair.part_name)
                except (JsonlError, UnicodeDecodeError) as err:
                    parser.error(
                        f"--resume: {err}; delete that part file to rerun its pair, or pass "
                        "--overwrite (instead of --resume) to start the folder over"
                    )
                fp = fingerprint(settings[pair.key])
                if any(r.get("settings_fingerprint") != fp for r in recs):
                    parser.error(
                        f"--resume: {parts / pair.part_name} was run with other settings "
                        "(seeds, hyperparameters or task config); use another --out"
                    )
                done.add(pair.key)
    remove_stale_tmp(parts)
    remove_stale_tmp(out)
    cache = getattr(args, "cache_dir", None) or ""
    write_manifest(out, args, settings, argv, cache)

    finished = 0
    bar = tqdm(pairs, desc="into-bench", unit="pair", disable=args.no_progress, file=sys.stderr)
    for pair in bar:
        bar.set_postfix_str(pair.key)
        if pair.key in done:
            continue
        if args.fail_after is not None and finished >= args.fail_after:
            raise InjectedFailure(f"injected failure before {pair.key} (--_fail-after)")
        with jax.default_device(args.device):
            records = run_pair(
                pair,
                seeds,
                settings[pair.key],
                args.step_timing_calls,
                args.device,
                args.device_list,
            )
        atomic_write(parts / pair.part_name, "".join(dumps(r) + "\n" for r in records))
        rebuild_results(out)
        finished += 1
    bar.close()
    n = rebuild_results(out)
    print(f"wrote {n} episodes to {out / 'results.jsonl'} (manifest: {out / 'manifest.json'})")
    keys = {p.key for p in pairs}
    return [r for r in read_jsonl(out / "results.jsonl") if f"{r['task']}__{r['label']}" in keys]


# --------------------------------------------------------------------------------------
# Subcommands
# --------------------------------------------------------------------------------------
def _common_run_args(p: argparse.ArgumentParser, seeds_default: int | None) -> None:
    if seeds_default is None:
        p.add_argument("--seeds", type=positive_int, required=True, help="number of seeds N")
    else:
        p.add_argument("--seeds", type=positive_int, default=seeds_default, help="seeds N")
    p.add_argument("--first-seed", type=nonneg_int, default=0, help="seeds are FIRST..FIRST+N-1")
    p.add_argument("--episode-steps", type=positive_int, help="episode budget (control steps)")
    p.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help="method.key=JSON or task.key=JSON override (repeatable)",
    )
    p.add_argument("--resume", action="store_true", help="skip (task, method) pairs done in DIR")
    p.add_argument("--overwrite", action="store_true", help="delete earlier results in DIR")
    p.add_argument(
        "--devices",
        type=positive_int,
        help="devices to split the seeds over (default: all visible devices)",
    )
    p.add_argument("--label", help="run label for the manifest (default: cpu / gpu)")
    p.add_argument(
        "--step-timing-calls",
        type=nonneg_int,
        default=20,
        help="calls of a jitted MPC step to time (median); 0 skips it",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--_fail-after", dest="fail_after", type=int, help=argparse.SUPPRESS)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="into-bench", description="InTO benchmarks: the paper's Table I on MJX."
    )
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("quick", help="cartpole, all four methods, a few seeds, on the CPU")
    p.add_argument("--out", default=os.path.join("out", "quick"))
    p.add_argument("--tasks", default="cartpole")
    _common_run_args(p, seeds_default=3)
    # Quick must finish in minutes on a laptop CPU, where each MJX program costs about
    # a minute to compile: a 7 s budget (iLQG swings up in 4.5-5.7 s here), no second
    # program for step timing (time per step comes from the episode batch), and a
    # fresh folder each time.
    p.set_defaults(episode_steps=700, step_timing_calls=0, overwrite=True)

    p = sub.add_parser("run", help="run tasks x methods x seeds; results to DIR")
    p.add_argument("--tasks", required=True, help="T1,T2 or all")
    p.add_argument(
        "--methods",
        default="all",
        help="comma-separated, e.g. into,mppi,naive,ilqg,into-adaptive,ps,cem,gradshoot; "
        "or all (every registered method)",
    )
    p.add_argument("--out", required=True)
    _common_run_args(p, seeds_default=None)

    p = sub.add_parser("ablate", help="InTO variants on one task (same table)")
    p.add_argument("--task", required=True)
    p.add_argument("--out", required=True)
    _common_run_args(p, seeds_default=None)

    p = sub.add_parser("table", help="markdown Table I of DIR beside the paper's")
    p.add_argument("dir")
    p.add_argument("--out", help="also write the markdown to this file")

    p = sub.add_parser("plot", help="PNG plots of DIR (in DIR/plots)")
    p.add_argument("dir")
    p.add_argument("--out", help="folder for the PNGs (default DIR/plots)")

    p = sub.add_parser("video", help="render one closed-loop episode to MP4")
    p.add_argument("--task", required=True)
    p.add_argument("--method", required=True)
    p.add_argument("--seed", type=nonneg_int, default=0)
    p.add_argument("--out", required=True, help="FILE.mp4")
    p.add_argument("--steps", type=positive_int, help="control steps (default: episode budget)")
    p.add_argument("--every", type=positive_int, default=1, help="render every n-th step")
    p.add_argument("--fps", type=float, help="frames per second (default: real time)")
    p.add_argument("--width", type=positive_int, default=320)
    p.add_argument("--height", type=positive_int, default=240)
    p.add_argument("--camera", help="camera name or id (default: free camera)")
    p.add_argument("--set", action="append", metavar="KEY=VALUE")
    return parser


def _prepare_run(parser, args, argv, pairs_fn) -> list[dict]:
    import jax

    import tasks as task_registry
    from into_jax import methods

    args.seed_list = list(range(args.first_seed, args.first_seed + args.seeds))
    if args.resume and args.overwrite:
        parser.error("--resume and --overwrite exclude each other")
    task_over, method_over = parse_sets(parser, args.set, methods.names())
    if args.episode_steps is not None:
        task_over["episode_steps"] = args.episode_steps
    out = make_out_dir(parser, args.out)
    # The lock comes before any task is built (building traces MJX) and is held until
    # the run's last record is written.
    with lock_folder(parser, out):
        args.cache_dir = setup_compilation_cache()
        pairs = pairs_fn(task_registry, methods, task_over, method_over)
        if not hasattr(args, "device"):
            args.device = jax.devices()[0]
        return execute(parser, args, pairs, argv)


LOCK_NAME = ".into-bench.lock"


def make_out_dir(parser, folder: str, flag: str = "--out") -> Path:
    """Creates the output folder (and parents); exit 2 naming ``flag`` if it cannot."""
    out = Path(folder)
    if out.exists() and not out.is_dir():
        parser.error(f"{flag} {folder}: is a file, not a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        parser.error(f"{flag} {folder}: cannot create the folder: {err.strerror or err}")
    if not os.access(out, os.W_OK | os.X_OK):
        parser.error(f"{flag} {folder}: the folder is not writable")
    return out


@contextlib.contextmanager
def lock_folder(parser, out: Path):
    """Holds an exclusive ``fcntl.flock`` on ``out/.into-bench.lock`` (with our pid in
    it); exit 2 with "OUT is in use by pid N" when another process holds it."""
    import fcntl

    path = out / LOCK_NAME
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    except OSError as err:
        parser.error(f"--out {out}: cannot create the lock file {path}: {err.strerror or err}")
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            owner = os.pread(fd, 64, 0).decode("ascii", "replace").strip() or "unknown"
            parser.error(
                f"--out {out}: {out} is in use by pid {owner} (another into-bench run); "
                "wait for it to finish or use another --out"
            )
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        yield path
    finally:
        os.close(fd)  # releases the lock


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

    Values are JSON (``json.loads``); a bare identifier (``schur``) is taken as a string.
    A bare item without ``=`` names a preset: ``into[paper]`` -> ``{"preset": "paper"}``.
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
        raw = raw.strip()
        try:
            overrides[key] = json.loads(raw)
        except json.JSONDecodeError:
            if not _BARE.match(raw):
                parser.error(f"--methods {spec!r}: value {raw!r} of {key} is not JSON")
            overrides[key] = raw
    return name, overrides


def method_pairs(parser, task_names, specs, task_over, method_over) -> list[Pair]:
    """Pairs for ``task_names`` x method ``specs``; ``--set`` applies below the spec's own."""
    pairs = []
    for t in task_names:
        for spec in specs:
            name, own = parse_method_spec(parser, spec, _method_names())
            label = spec.replace(" ", "")
            pairs.append(
                Pair(t, name, label, {**method_over.get(name, {}), **own}, dict(task_over))
            )
    return pairs


def _method_names() -> list[str]:
    from into_jax import methods

    return methods.names()


def _standard_pairs(parser, args):
    def make(task_registry, methods, task_over, method_over):
        task_names = parse_list(parser, args.tasks, task_registry.names(), "tasks")
        if args.methods.strip() == "all":
            specs = methods.names()
        else:
            specs = list(dict.fromkeys(split_methods(args.methods)))
            if not specs:
                parser.error("--methods: no methods given")
        pairs = method_pairs(parser, task_names, specs, task_over, method_over)
        unused = sorted(set(method_over) - {p.method for p in pairs})
        if unused:
            parser.error(f"--set {unused[0]}.*: method {unused[0]!r} is not among --methods")
        return pairs

    return make


def _fmt(v: float) -> str:
    return json.dumps(float(v)) if v != int(v) else json.dumps(float(v)).rstrip("0").rstrip(".")


def ablation_specs(task, methods, base: dict[str, Any]) -> list[str]:
    """InTO variants: sample_around, covariance, k in {0, 0.5, 1}, beta x {0.1, 1, 10}."""
    hyper = effective_hyperparameters("into", task, base) or {
        "sample_around": "previous",
        "covariance": "quu",
        "k": 1.0,
        **methods.hyperparameters("into", task, **base),
    }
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


def ablation_pairs(parser, args):
    def make(task_registry, methods, task_over, method_over):
        task_names = parse_list(parser, args.task, task_registry.names(), "tasks", "--task")
        unused = sorted(set(method_over) - {"into"})
        if unused:
            parser.error(f"--set {unused[0]}.*: ablate runs InTO only (use into.key=...)")
        pairs = []
        for t in task_names:
            try:
                task = task_registry.get(t, **task_over)
                specs = ablation_specs(task, methods, method_over.get("into", {}))
            except (ValueError, TypeError) as err:
                parser.error(f"{t}: {err}")
            pairs += method_pairs(parser, [t], specs, task_over, method_over)
        return pairs

    return make


def cmd_run(parser, args, argv) -> int:
    from benchmarks import report

    records = _prepare_run(parser, args, argv, _standard_pairs(parser, args))
    print(report.markdown_table(records, manifest=_load_manifest(Path(args.out))))
    return 0


def cmd_quick(parser, args, argv) -> int:
    import jax

    from benchmarks import report
    from into_jax.methods import PAPER_METHODS

    # The paper's four, InTO twice: the recommended settings and the paper's own.
    args.methods = ",".join(["into", "into[paper]", *PAPER_METHODS[1:]])
    args.device = jax.devices("cpu")[0]
    args.label = args.label or "cpu"
    records = _prepare_run(parser, args, argv, _standard_pairs(parser, args))
    print(report.quick_table(records))
    return 0


def cmd_ablate(parser, args, argv) -> int:
    from benchmarks import report

    records = _prepare_run(parser, args, argv, ablation_pairs(parser, args))
    print(report.markdown_table(records, manifest=_load_manifest(Path(args.out))))
    return 0


class ManifestError(ValueError):
    """``manifest.json`` does not parse or is not a JSON object."""


def _load_manifest(out: Path) -> dict | None:
    path = out / "manifest.json"
    if not path.exists():
        return None
    try:
        manifest = json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise ManifestError(f"{path}: not JSON ({err})") from None
    if not isinstance(manifest, dict):
        raise ManifestError(f"{path}: expected a JSON object, got {type(manifest).__name__}")
    return manifest


def _load_results(parser, folder: str) -> tuple[list[dict], dict | None]:
    out = Path(folder)
    path = out / "results.jsonl"
    if not path.exists():
        parser.error(f"{folder}: no results.jsonl (run `into-bench run --out {folder}` first)")
    try:
        numbered = read_jsonl_numbered(path)
    except JsonlError as err:
        parser.error(f"{path}: not JSON Lines: line {err.lineno}: {err.msg}")
    except (OSError, UnicodeDecodeError) as err:
        parser.error(f"{path}: cannot read: {err}")
    if not numbered:
        parser.error(f"{path}: no episodes")
    for lineno, rec in numbered:
        problem = check_record(rec)
        if problem:
            parser.error(f"{path}: line {lineno}: not a result record: {problem}")
    try:
        manifest = _load_manifest(out)
    except ManifestError as err:
        parser.error(f"{err}; move it away to report without it")
    return [rec for _, rec in numbered], manifest


def cmd_table(parser, args, argv) -> int:
    from benchmarks import report

    records, manifest = _load_results(parser, args.dir)
    if args.out:
        target = Path(args.out)
        if target.is_dir():
            parser.error(f"--out {args.out}: is a folder; give a file name such as table.md")
        for above in target.parents:
            if above.exists() and not above.is_dir():
                parser.error(f"--out {args.out}: {above} is a file, not a folder")
    text = report.full_report(records, manifest)
    print(text)
    if args.out:
        try:
            atomic_write(target, text + "\n")
        except OSError as err:
            parser.error(f"--out {args.out}: cannot write: {err.strerror or err}")
        print(f"wrote {args.out}", file=sys.stderr)
    return 0


def cmd_plot(parser, args, argv) -> int:
    from benchmarks import report

    records, _ = _load_results(parser, args.dir)
    folder = Path(args.out) if args.out else Path(args.dir) / "plots"
    make_out_dir(parser, str(folder), "--out" if args.out else "DIR")
    try:
        files = report.plot(records, folder)
    except ImportError as err:
        print(f"into-bench plot: needs matplotlib (pip install matplotlib): {err}", file=sys.stderr)
        return 1
    for f in files:
        print(f)
    return 0


def cmd_video(parser, args, argv) -> int:
    import tasks as task_registry
    from benchmarks import video
    from into_jax import methods

    if args.task not in task_registry.names():
        parser.error(
            f"--task: unknown task {args.task!r}; known: {', '.join(task_registry.names())}"
        )
    if args.method not in methods.names():
        parser.error(
            f"--method: unknown method {args.method!r}; known: {', '.join(methods.names())}"
        )
    setup_compilation_cache()
    task_over, method_over = parse_sets(parser, args.set, methods.names())
    pair = Pair(args.task, args.method, args.method, method_over.get(args.method, {}), task_over)
    try:
        task, controller = build(pair)
    except (ValueError, TypeError) as err:
        parser.error(f"{args.task} / {args.method}: {err}")
    try:
        n = video.record(
            task,
            controller,
            seed=args.seed,
            out=args.out,
            steps=args.steps,
            every=args.every,
            fps=args.fps,
            width=args.width,
            height=args.height,
            camera=args.camera,
        )
    except video.VideoUnavailable as err:
        print(f"into-bench video: {err}", file=sys.stderr)
        return 1
    print(f"wrote {n} frames to {args.out}")
    return 0


COMMANDS = {
    "quick": cmd_quick,
    "run": cmd_run,
    "ablate": cmd_ablate,
    "table": cmd_table,
    "plot": cmd_plot,
    "video": cmd_video,
}


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command == "video" and "mujoco" not in sys.modules:
        # Headless rendering: MuJoCo picks its GL backend when it is first imported.
        os.environ.setdefault("MUJOCO_GL", "egl")
    sub = parser._subparsers._group_actions[0].choices[args.command]  # noqa: SLF001
    try:
        return COMMANDS[args.command](sub, args, argv)
    except InjectedFailure as err:
        print(f"into-bench: {err}", file=sys.stderr)
        raise SystemExit(3) from err


if __name__ == "__main__":
    sys.exit(main())
