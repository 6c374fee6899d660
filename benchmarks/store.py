"""The results folder of ``into-bench``: lock, part files, manifest, resume, JSON Lines.

Layering (no import circles): :mod:`into_jax_benchmarks.spec` <- :mod:`into_jax_benchmarks.store` <-
:mod:`into_jax_benchmarks.runner` <- :mod:`into_jax_benchmarks.cli`. This module imports only
:mod:`into_jax_benchmarks.spec` (for :class:`~into_jax_benchmarks.spec.Pair`, ``dumps`` and
``fingerprint``); it runs nothing and imports JAX only to describe the devices in
the manifest.

A folder ``DIR`` holds ``parts/<task>__<label>.jsonl`` (one per finished pair),
``results.jsonl`` (the parts concatenated), ``manifest.json``, the lock file
``.into-bench.lock`` and, while a program's episodes run, ``chunks/<name>/``: the
newest saved carry of its episodes (:func:`save_chunk`, :func:`load_chunk`). Every
file is written through a unique temporary name (``NAME.<pid>.<hex>.tmp``) and
``os.replace`` (:func:`atomic_write`, which never replaces what is not a regular
file). Errors in the user's input (a folder that cannot be written, a locked folder,
a part file of other settings) go through ``parser.error`` (exit status 2, one line),
all found before the run creates anything (:func:`check_out_dir`,
:class:`FolderLock`). A write that fails once episodes have run raises
:class:`FolderError`, after saving the episodes elsewhere (:func:`rescue`).
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import importlib.util
import io
import json
import os
import re
import secrets
import shutil
import stat
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NamedTuple

from into_jax_benchmarks.spec import Pair, dumps, fingerprint

LOCK_NAME = ".into-bench.lock"


# --------------------------------------------------------------------------------------
# Atomic writes and temporary files
# --------------------------------------------------------------------------------------
def tmp_name(path: Path) -> Path:
    """A temporary name beside ``path``, unique to this process and call."""
    return path.with_name(f"{path.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp")


_KINDS = {
    stat.S_IFDIR: "a folder",
    stat.S_IFSOCK: "a socket",
    stat.S_IFBLK: "a block device",
}


def special_kind(path: str | os.PathLike) -> str | None:
    """What ``path`` (its symlinks followed) is where :func:`atomic_write` would write to
    it directly or refuse it: ``"a character device"``, ``"a FIFO"``, ``"a folder"``,
    ``"a socket"``, ``"a block device"``; ``None`` for a regular file or a new path."""
    try:
        mode = os.stat(path).st_mode
    except (FileNotFoundError, NotADirectoryError):  # a new path (or one under a file)
        return None
    if stat.S_ISREG(mode):
        return None
    if stat.S_ISCHR(mode):
        return "a character device"
    if stat.S_ISFIFO(mode):
        return "a FIFO"
    return _KINDS.get(stat.S_IFMT(mode), "not a regular file")


def atomic_write(path: Path, text: str | bytes) -> None:
    """Writes ``text`` (a str as UTF-8, or bytes) to ``path``, never replacing what is
    not a regular file.

    * A new path or a regular file (through its symlinks: the link stays): a unique
      ``<target>.<pid>.<hex>.tmp`` beside it, then ``os.replace``, so a reader sees
      the old or the new text, never a part; an old file's permission bits are kept.
    * A character device (``/dev/null``, a terminal) or a FIFO with a reader: written
      directly, in place.
    * Anything else (a folder, a socket, a block device, a FIFO nobody reads):
      ``OSError`` naming it; nothing is changed.
    """
    path = Path(path)
    real = Path(os.path.realpath(path))
    kind = special_kind(real)
    if kind is not None:
        _write_in_place(path, real, kind, text.encode("utf-8") if isinstance(text, str) else text)
        return
    data = text.encode("utf-8") if isinstance(text, str) else bytes(text)
    path.parent.mkdir(parents=True, exist_ok=True)  # (not a dangling link's target's)
    tmp = tmp_name(real)
    try:
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        with contextlib.suppress(FileNotFoundError):
            os.chmod(tmp, stat.S_IMODE(os.stat(real).st_mode))
        os.replace(tmp, real)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def _write_in_place(path: Path, real: Path, kind: str, data: bytes) -> None:
    """:func:`atomic_write` onto a character device or FIFO; other kinds are refused."""
    if kind == "a character device":
        with open(real, "wb") as f:
            f.write(data)
        return
    if kind != "a FIFO":
        code = errno.EISDIR if kind == "a folder" else errno.EINVAL
        raise OSError(code, f"is {kind}, not a file (left as it is)", str(path))
    try:  # non-blocking open: a FIFO without a reader fails at once instead of hanging
        fd = os.open(real, os.O_WRONLY | os.O_NONBLOCK)
    except OSError as err:
        if err.errno == errno.ENXIO:
            msg = "is a FIFO that nobody reads (left as it is)"
            raise OSError(errno.ENXIO, msg, str(path)) from None
        raise
    try:
        os.set_blocking(fd, True)
        data = bytes(data)
        while data:
            data = data[os.write(fd, data) :]
    finally:
        os.close(fd)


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
# A run needs little room (parts of a few kB each), but none at all is a full disk.
MIN_FREE_BYTES = 1 << 20
# The files of a results folder that must be regular files where they exist.
OWN_FILES = ("results.jsonl", "manifest.json", LOCK_NAME)


def _empty(parser, folder: str, flag: str) -> None:
    if not str(folder).strip():
        parser.error(f"{flag}: empty; give a folder name (e.g. {flag} out/run1)")


def _probe(parser, where: Path, folder: str, flag: str, what: str) -> None:
    """Creates and removes a folder in ``where``: exit 2 naming ``flag`` if it cannot
    (a read-only or special file system that permission bits do not show)."""
    try:
        os.rmdir(tempfile.mkdtemp(prefix=f".into-bench-probe-{os.getpid()}-", dir=where))
    except OSError as err:
        parser.error(f"{flag} {folder}: {what}: {err.strerror or err}")
    free = shutil.disk_usage(where).free
    if free < MIN_FREE_BYTES:
        parser.error(
            f"{flag} {folder}: its file system has {free} bytes free (a full disk); free "
            f"some space or use another {flag}"
        )


def check_out_dir(parser, folder: str, flag: str = "--out") -> Path:
    """Checks, creating nothing, that ``folder`` can be (or become) a results folder.

    Exit 2 naming ``flag`` for an empty name, a file in the way (the folder itself or
    a parent), a place where no folder can be created or written, a full disk
    (:data:`MIN_FREE_BYTES`), a ``parts`` that is not a folder, or one of
    :data:`OWN_FILES` that is not a regular file.
    """
    _empty(parser, folder, flag)
    out = Path(folder)
    if not out.exists():
        above = next((p for p in out.absolute().parents if p.exists()), None)
        if above is None or not above.is_dir():
            parser.error(f"{flag} {folder}: cannot create the folder: {above} is a file")
        _probe(parser, above, folder, flag, f"cannot create the folder in {above}")
        return out
    if not out.is_dir():
        parser.error(f"{flag} {folder}: is a file, not a folder")
    _probe(parser, out, folder, flag, "the folder is not writable")
    parts = out / "parts"
    if parts.exists() and not parts.is_dir():
        parser.error(
            f"{flag} {folder}: {parts} is a file, not a folder (the part files go there); "
            f"move it away or use another {flag}"
        )
    if parts.is_dir():
        _probe(parser, parts, folder, flag, f"{parts} is not writable")
    for name in OWN_FILES:
        kind = special_kind(out / name)
        if kind is not None:
            parser.error(
                f"{flag} {folder}: {out / name} is {kind}, not a file; move it away or use "
                f"another {flag}"
            )
    return out


def make_out_dir(parser, folder: str, flag: str = "--out") -> Path:
    """Creates the output folder (and parents); exit 2 naming ``flag`` if it cannot."""
    _empty(parser, folder, flag)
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


class FolderLock:
    """An exclusive ``fcntl.flock`` on ``out/.into-bench.lock`` for a whole run, taken
    in two steps so that a refused run creates nothing.

    Entering takes the lock file where it already exists (creating nothing; our pid
    goes into it): exit 2 with "OUT is in use by pid N" when another process holds
    it, before any task is built. :meth:`acquire`, once everything is checked,
    creates the folder and the lock file where missing and takes the lock (if not yet
    held). Leaving releases it.
    """

    def __init__(self, parser, out: Path, flag: str = "--out"):
        self.parser, self.out, self.flag = parser, Path(out), flag
        self.path = self.out / LOCK_NAME
        self.acquired = False
        self._fd: int | None = None

    def __enter__(self) -> FolderLock:
        if os.path.lexists(self.path):
            self._take(os.O_RDWR)
        return self

    def __exit__(self, *exc: Any) -> None:
        if self._fd is not None:
            os.close(self._fd)  # releases the lock
            self._fd = None

    def acquire(self) -> Path:
        """Creates the folder and the lock file where missing and holds the lock."""
        if self._fd is None:
            make_out_dir(self.parser, str(self.out), self.flag)
            self._take(os.O_RDWR | os.O_CREAT)
        self.acquired = True
        return self.path

    def _take(self, flags: int) -> None:
        import fcntl

        try:
            fd = os.open(self.path, flags, 0o644)
        except OSError as err:
            self.parser.error(
                f"{self.flag} {self.out}: cannot open the lock file {self.path}: "
                f"{err.strerror or err}"
            )
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            owner = os.pread(fd, 64, 0).decode("ascii", "replace").strip() or "unknown"
            os.close(fd)
            self.parser.error(
                f"{self.flag} {self.out}: {self.out} is in use by pid {owner} (another "
                f"into-bench run); wait for it to finish or use another {self.flag}"
            )
        except OSError as err:
            os.close(fd)
            self.parser.error(
                f"{self.flag} {self.out}: cannot lock {self.path}: {err.strerror or err}"
            )
        self._fd = fd
        try:  # the owner's pid, for the message of a second run
            os.ftruncate(fd, 0)
            os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        except OSError as err:
            self.parser.error(
                f"{self.flag} {self.out}: cannot write the lock file {self.path}: "
                f"{err.strerror or err}"
            )


@contextlib.contextmanager
def lock_folder(parser, out: Path):
    """Holds an exclusive ``fcntl.flock`` on ``out/.into-bench.lock`` (with our pid in
    it), creating the folder if needed; exit 2 with "OUT is in use by pid N" when
    another process holds it (:class:`FolderLock` in one step)."""
    with FolderLock(parser, out) as lock:
        yield lock.acquire()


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
    *,
    prepare: bool = True,
) -> set[str]:
    """Checks and prepares ``out`` for a run: the keys of the pairs already done there.

    Earlier parts or chunk files need ``resume`` (kept: each part must match its pair's
    fingerprint; a chunk is checked when its program runs) or ``overwrite`` (parts,
    chunks, manifest and results deleted). With ``prepare`` (the folder locked) the
    deletions happen, stale temporary files go and ``parts`` is created; without it
    nothing is changed (the checks only, before the folder exists).
    """
    parts = out / "parts"
    done: set[str] = set()
    chunks = saved_chunks(out)
    if chunks and not (resume or overwrite):
        name, step = chunks[0]
        parser.error(
            f"--out {out}: holds episodes in progress ({out / CHUNKS / name}, step {step}); "
            "pass --resume to continue them or --overwrite to start over"
        )
    if chunks and overwrite and prepare:
        remove_chunks(out)
    if parts.is_dir():
        existing = {p.name for p in parts.glob("*.jsonl")}
        for name in sorted(existing):
            if not (parts / name).is_file():
                kind = special_kind(parts / name) or "a broken link"
                parser.error(f"--out {out}: {parts / name} is {kind}, not a file; move it away")
        if existing and not (resume or overwrite):
            parser.error(
                f"--out {out}: already holds results; pass --resume to continue it or "
                "--overwrite to start over"
            )
        if overwrite and prepare:
            for name in existing:
                (parts / name).unlink()
            for name in ("manifest.json", "results.jsonl"):
                (out / name).unlink(missing_ok=True)
        for pair in pairs:
            if resume and pair.part_name in existing:
                try:
                    recs = read_jsonl(parts / pair.part_name)
                except (JsonlError, UnicodeDecodeError, OSError) as err:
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
    elif parts.exists():
        parser.error(f"--out {out}: {parts} is a file, not a folder; move it away")
    if prepare:
        remove_stale_tmp(parts)
        remove_stale_tmp(out)
        try:
            parts.mkdir(exist_ok=True)
        except OSError as err:
            parser.error(f"--out {out}: cannot create {parts}: {err.strerror or err}")
    return done


class FolderError(Exception):
    """A write into the results folder failed once the run had begun (one line: what
    failed, and where the episodes it could not write were saved)."""


def rescue(pair: Pair, text: str) -> str:
    """Saves a part's text outside the results folder, in a new file of the system's
    temporary folder (or, failing that, on stdout); returns where it went."""
    try:
        fd, name = tempfile.mkstemp(
            prefix=f"into-bench-{os.getpid()}-", suffix="-" + pair.part_name
        )
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
        return name
    except OSError:
        sys.stdout.write(text)
        sys.stdout.flush()
        return "stdout (printed above: one JSON object per line)"


def write_part(out: Path, pair: Pair, records: Sequence[dict]) -> None:
    """``parts/<pair's part name>`` (atomically), then ``results.jsonl`` rebuilt.

    Raises:
      FolderError: either write failed; where the part was not written its records
        are saved first (:func:`rescue`) and the message says where.
    """
    path = out / "parts" / pair.part_name
    text = "".join(dumps(r) + "\n" for r in records)
    try:
        atomic_write(path, text)
    except OSError as err:
        where = rescue(pair, text)
        raise FolderError(
            f"cannot write {path}: {err.strerror or err}; its {len(records)} episodes are "
            f"saved in {where} (copy them to {path} once it can be written: --resume then "
            "keeps them)"
        ) from err
    try:
        rebuild_results(out)
    except OSError as err:
        raise FolderError(
            f"wrote {path} but cannot rebuild {out / 'results.jsonl'}: {err.strerror or err} "
            "(a --resume run rebuilds it)"
        ) from err


def kept_parts(out: Path, pairs: Sequence[Pair]) -> list[str]:
    """The part files of ``pairs`` that ``out/parts`` holds (in the pairs' order)."""
    return [p.part_name for p in pairs if (out / "parts" / p.part_name).is_file()]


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


# --------------------------------------------------------------------------------------
# Chunk files: the episodes of a program that is still running
# --------------------------------------------------------------------------------------
CHUNKS = "chunks"
# The layout of a chunk file; a reader refuses (and a run recomputes) any other.
CHUNK_FORMAT = "into-bench-chunk-1"
_CHUNK_JSON = re.compile(r"^step-(\d{8})\.json$")


def chunk_folder(out: Path, name: str) -> Path:
    """Where the chunk files of the program ``name`` go: ``out/chunks/name``."""
    return Path(out) / CHUNKS / name


def _fsync_folder(folder: Path) -> None:
    """Makes the folder's entries (a rename) durable, where the system allows it."""
    with contextlib.suppress(OSError):
        fd = os.open(folder, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def save_chunk(folder: Path, step: int, leaves: Sequence[Any], meta: dict) -> Path:
    """Saves a program's episode carry after ``step`` loop iterations; returns the
    sidecar's path.

    ``step-<step>.npz`` holds the carry's leaves (``leaf_00000``, ... in the order of
    ``jax.tree.leaves``), ``step-<step>.json`` its description: ``meta`` (what made it:
    the fingerprint, the times so far), the step, the npz's size and sha256 and each
    leaf's shape and dtype. Each is written through a temporary file, fsync'ed and
    renamed (:func:`atomic_write`), the npz first: the sidecar, written last, makes the
    chunk count, so a chunk is complete or absent. Only then are the folder's other
    chunk files deleted (the newest complete one is kept).
    """
    import numpy as np

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    stem = f"step-{int(step):08d}"
    arrays = [np.asarray(a) for a in leaves]
    buf = io.BytesIO()
    np.savez(buf, **{f"leaf_{i:05d}": a for i, a in enumerate(arrays)})
    data = buf.getvalue()
    atomic_write(folder / f"{stem}.npz", data)
    side = dict(
        meta,
        format=CHUNK_FORMAT,
        step=int(step),
        npz=f"{stem}.npz",
        bytes=len(data),
        sha256=hashlib.sha256(data).hexdigest(),
        leaves=[[list(a.shape), a.dtype.str] for a in arrays],
    )
    atomic_write(folder / f"{stem}.json", dumps(side, indent=1, sort_keys=True) + "\n")
    _fsync_folder(folder)
    keep = {f"{stem}.npz", f"{stem}.json"}
    for path in folder.glob("step-*"):
        if path.name not in keep and not path.name.endswith(".tmp"):
            path.unlink(missing_ok=True)
    return folder / f"{stem}.json"


class Chunk(NamedTuple):
    """A saved carry: ``step`` (loop iterations run), ``leaves`` (NumPy arrays),
    ``meta`` (its sidecar) and ``path`` (the npz)."""

    step: int
    leaves: list
    meta: dict
    path: Path


def chunk_steps(folder: Path) -> list[int]:
    """The steps of the sidecars in ``folder``, newest first (none: ``[]``)."""
    if not Path(folder).is_dir():
        return []
    found = (_CHUNK_JSON.match(p.name) for p in Path(folder).iterdir())
    return sorted((int(m.group(1)) for m in found if m), reverse=True)


def load_chunk(
    folder: Path,
    made_with: dict,
    leaves: Sequence[tuple[tuple[int, ...], str]],
    report=None,
) -> Chunk | None:
    """The newest chunk in ``folder`` that is complete, intact and of this program;
    ``None`` where there is none.

    ``made_with``: what the program's fingerprint is made of (settings, code, versions,
    device), compared with the sidecar's; ``leaves``: the ``(shape, dtype.str)`` of each
    leaf of the program's carry. A chunk that fails a check (its sidecar not JSON, its
    npz missing, truncated or of another sha256, other arrays, another fingerprint) is
    reported as one line through ``report(line)`` and skipped, so the next older one,
    or step 0, is used instead: a damaged file is never read as good.
    """
    import numpy as np

    folder = Path(folder)
    remove_stale_tmp(folder)
    want = fingerprint(made_with)
    for step in chunk_steps(folder):
        side_path = folder / f"step-{step:08d}.json"
        try:
            side = json.loads(side_path.read_text(encoding="utf-8"))
            problem = None if isinstance(side, dict) else "not a JSON object"
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
            side, problem = {}, f"not readable as JSON ({type(err).__name__}: truncated or corrupt)"
        if problem is None:
            problem = _chunk_problem(folder, step, side, want, made_with, leaves)
        if isinstance(problem, str):
            if report is not None:
                report(f"{side_path}: {problem}; not used")
            continue
        data = problem  # the npz's bytes, checked
        with np.load(io.BytesIO(data), allow_pickle=False) as npz:
            arrays = [npz[f"leaf_{i:05d}"] for i in range(len(leaves))]
        return Chunk(step=step, leaves=arrays, meta=side, path=folder / side["npz"])
    return None


def _chunk_problem(folder, step, side, want, made_with, leaves) -> str | bytes:
    """What is wrong with a chunk (a line), or its npz's bytes where nothing is."""
    import numpy as np

    if side.get("format") != CHUNK_FORMAT or side.get("step") != step:
        return f"not a chunk file of this layout ({CHUNK_FORMAT}, step {step})"
    if side.get("fingerprint") != want:
        theirs = side.get("made_with") if isinstance(side.get("made_with"), dict) else {}
        differ = sorted(
            k for k in set(theirs) | set(made_with) if theirs.get(k) != made_with.get(k)
        )
        return f"made by another program (other {', '.join(differ) or 'settings'})"
    npz = folder / str(side.get("npz"))
    if npz.parent != folder or not npz.is_file():
        return f"its data file {npz.name} is missing"
    data = npz.read_bytes()
    if len(data) != side.get("bytes"):
        return f"{npz.name} is truncated or corrupt ({len(data)} bytes, not {side.get('bytes')})"
    if hashlib.sha256(data).hexdigest() != side.get("sha256"):
        return f"{npz.name} is corrupt (its sha256 differs from the sidecar's)"
    expect = [[list(shape), str(dtype)] for shape, dtype in leaves]
    if side.get("leaves") != expect:
        return f"{npz.name} holds other arrays than this program's carry"
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as f:
            names = sorted(f.files)
            got = [[list(f[n].shape), f[n].dtype.str] for n in names]
    except (ValueError, OSError, EOFError) as err:
        return f"{npz.name} is not a readable npz ({type(err).__name__})"
    if names != [f"leaf_{i:05d}" for i in range(len(leaves))] or got != expect:
        return f"{npz.name} holds other arrays than this program's carry"
    return data


def remove_chunks(out: Path, name: str | None = None) -> None:
    """Deletes the chunk files of the program ``name`` (``None``: all of ``out``)."""
    target = Path(out) / CHUNKS if name is None else chunk_folder(out, name)
    if target.is_dir() and not target.is_symlink():
        shutil.rmtree(target)
    with contextlib.suppress(OSError):
        (Path(out) / CHUNKS).rmdir()  # only where empty


def saved_chunks(out: Path) -> list[tuple[str, int]]:
    """``[(program name, step)]`` of the chunk files in ``out`` (each program's newest)."""
    root = Path(out) / CHUNKS
    if not root.is_dir():
        return []
    found = []
    for folder in sorted(p for p in root.iterdir() if p.is_dir()):
        steps = chunk_steps(folder)
        if steps:
            found.append((folder.name, steps[0]))
    return found


_CODE: list[str] = []


def code_fingerprint() -> str:
    """sha256 (16 hex digits) of the source that makes the episodes: every ``.py`` and
    ``.xml`` file of the ``into_jax`` package (the bundled tasks included) and this
    package's ``runner.py``; found without importing them (so without JAX)."""
    if not _CODE:
        digest = hashlib.sha256()
        found = importlib.util.find_spec("into_jax")
        roots = list(found.submodule_search_locations or []) if found else []
        files = []
        for root in roots:
            for base, dirs, names in os.walk(root, followlinks=True):
                dirs[:] = sorted(d for d in dirs if d != "__pycache__")
                files += [
                    (os.path.relpath(os.path.join(base, n), root), os.path.join(base, n))
                    for n in names
                    if n.endswith((".py", ".xml"))
                ]
        files.append(("into_jax_benchmarks/runner.py", str(Path(__file__).with_name("runner.py"))))
        for rel, path in sorted(files):
            digest.update(rel.encode() + b"\0" + Path(path).read_bytes() + b"\0")
        _CODE.append(digest.hexdigest()[:16])
    return _CODE[0]
