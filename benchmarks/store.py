"""The results folder of ``into-bench``: lock, part files, manifest, resume, JSON Lines.

Layering (no import circles): :mod:`benchmarks.spec` <- :mod:`benchmarks.store` <-
:mod:`benchmarks.runner` <- :mod:`benchmarks.cli`. This module imports only
:mod:`benchmarks.spec` (for :class:`~benchmarks.spec.Pair`, ``dumps`` and
``fingerprint``); it runs nothing and imports JAX only to describe the devices in
the manifest.

A folder ``DIR`` holds ``parts/<task>__<label>.jsonl`` (one per finished pair),
``results.jsonl`` (the parts concatenated), ``manifest.json`` and the lock file
``.into-bench.lock``. Every file is written through a unique temporary name
(``NAME.<pid>.<hex>.tmp``) and ``os.replace``. Errors in the user's input (a folder
that cannot be written, a locked folder, a part file of other settings) go through
``parser.error`` (exit status 2, one line).
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import secrets
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from benchmarks.spec import Pair, dumps, fingerprint

LOCK_NAME = ".into-bench.lock"


# --------------------------------------------------------------------------------------
# Atomic writes and temporary files
# --------------------------------------------------------------------------------------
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


# --------------------------------------------------------------------------------------
# JSON Lines
# --------------------------------------------------------------------------------------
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


# --------------------------------------------------------------------------------------
# The folder and its lock
# --------------------------------------------------------------------------------------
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


# --------------------------------------------------------------------------------------
# Part files, results.jsonl, resume
# --------------------------------------------------------------------------------------
def finished_pairs(
    parser,
    out: Path,
    pairs: Sequence[Pair],
    settings: dict[str, dict],
    resume: bool,
    overwrite: bool,
) -> set[str]:
    """Prepares ``out`` for a run: the keys of the pairs already done there.

    Earlier parts need ``resume`` (kept: each must match its pair's fingerprint) or
    ``overwrite`` (parts, manifest and results deleted); stale temporary files go.
    """
    parts = out / "parts"
    done: set[str] = set()
    if parts.exists():
        existing = {p.name for p in parts.glob("*.jsonl")}
        if existing and not (resume or overwrite):
            parser.error(
                f"--out {out}: already holds results; pass --resume to continue it or "
                "--overwrite to start over"
            )
        if overwrite:
            for name in existing:
                (parts / name).unlink()
            for name in ("manifest.json", "results.jsonl"):
                (out / name).unlink(missing_ok=True)
        for pair in pairs:
            if resume and pair.part_name in existing:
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
    return done


def write_part(out: Path, pair: Pair, records: Sequence[dict]) -> None:
    """``parts/<pair's part name>`` (atomically), then ``results.jsonl`` rebuilt."""
    atomic_write(out / "parts" / pair.part_name, "".join(dumps(r) + "\n" for r in records))
    rebuild_results(out)


def rebuild_results(out: Path) -> int:
    """``results.jsonl`` = all finished parts (sorted by name), written atomically."""
    parts = sorted((out / "parts").glob("*.jsonl"))
    text = "".join(p.read_text(encoding="utf-8") for p in parts)
    atomic_write(out / "results.jsonl", text)
    return sum(1 for line in text.splitlines() if line.strip())


# --------------------------------------------------------------------------------------
# The manifest
# --------------------------------------------------------------------------------------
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


def write_manifest(
    out: Path,
    pairs_settings: dict,
    argv: Sequence[str],
    *,
    label: str,
    seeds: Sequence[int],
    devices_used: Sequence[Any],
    step_timing_calls: int,
    cache_dir: str,
) -> None:
    """Writes ``out/manifest.json``: this run's description, the earlier commands and
    pairs kept (a corrupt earlier manifest is kept beside it, with a message)."""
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
        label=label,
        command=command,
        commands=[*old.get("commands", []), command],
        created=old.get("created") or time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        updated=time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        versions=versions(),
        backend=jax.default_backend(),
        devices=[str(d) for d in jax.devices()],
        device_kind=jax.devices()[0].device_kind,
        num_devices_used=len(devices_used),
        devices_used=[str(d) for d in devices_used],
        git_commit=git_commit(),
        compilation_cache_dir=cache_dir,
        seeds=list(seeds),
        step_timing_calls=step_timing_calls,
        pairs={**old.get("pairs", {}), **pairs_settings},
    )
    atomic_write(path, dumps(manifest, indent=2, sort_keys=True) + "\n")


class ManifestError(ValueError):
    """``manifest.json`` does not parse or is not a JSON object."""


def load_manifest(out: Path) -> dict | None:
    """``out/manifest.json`` (``None`` if there is none); ``ManifestError`` if corrupt."""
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


def load_results(parser, folder: str) -> tuple[list[dict], dict | None]:
    """The records of ``folder/results.jsonl`` (each checked) and its manifest; any
    problem exits 2 naming the file and line."""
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
        manifest = load_manifest(out)
    except ManifestError as err:
        parser.error(f"{err}; move it away to report without it")
    return [rec for _, rec in numbered], manifest
