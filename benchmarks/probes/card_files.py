"""Files that travel to and from a card (``gpu_run.sh``): JAX's compilation cache
packed under a size budget, and archives split into parts that fit what comes back.

What comes back from a card is at most 8 files of at most 16 MiB each (``$OUT``), and
what goes to it (the working tree with the carried folders) at most 64 MiB, of which
the wheels in ``.whl`` take about 31 MiB. So:

* ``put FILE --out DIR``: ``FILE`` into ``DIR`` whole where it is at most
  ``--part-bytes`` (15 MB), else as ``NAME.part-1ofN`` ... ``NAME.part-NofN``;
* ``get NAME --from DIR --to FILE``: ``DIR/NAME`` or the newest complete set of its
  parts joined into ``FILE`` (exit 1 where there is neither);
* ``pack-cache --cache CACHE --out DIR``: the cache's entries, the most recently used
  first, as far as the budget goes (``--max-bytes``; ``auto``: at most 25 MB and no
  more than the carried tree leaves of 64 MiB, ``--tree``), in one gzipped tar split
  into ``jaxcache.tgz.part-KofN`` (never more parts than ``--max-files`` leaves room
  for beside what ``DIR`` holds);
* ``restore-cache --from DIR --cache CACHE``: the newest complete set of
  ``jaxcache.tgz.part-*`` in ``DIR``, checked whole (gzip's CRC, tar's structure,
  safe names) before anything is written, then extracted into ``CACHE`` (entries
  already there kept). A missing, incomplete or damaged set is one line and no files:
  JAX then compiles as on a bare machine.

Only the standard library: it runs before JAX starts. A cache entry is every file of
one key (``KEY-cache``, and ``KEY-atime`` where JAX keeps one); it is used when the
same program is compiled again with the same jax, jaxlib and device, and it changes
no result.
"""

from __future__ import annotations

import argparse
import io
import os
import re
import shutil
import sys
import tarfile
import tempfile
from collections.abc import Sequence
from pathlib import Path

PART_BYTES = 15_000_000  # under the 16 MiB a returned file may have
CACHE_CAP_BYTES = 25_000_000  # the most of the carried 64 MiB the cache may take
CARRY_LIMIT_BYTES = 64 * 2**20  # the working tree that travels
CARRY_MARGIN_BYTES = 2 * 2**20  # for what else grows between two runs
MAX_FILES = 8  # files that come back from $OUT
CACHE_NAME = "jaxcache.tgz"
_PART = re.compile(r"^(?P<name>.+)\.part-(?P<k>\d+)of(?P<n>\d+)$")


def say(line: str) -> None:
    print(f"card_files: {line}", file=sys.stderr, flush=True)


# --------------------------------------------------------------------------------------
# Parts
# --------------------------------------------------------------------------------------
def split_file(path: Path, out: Path, part_bytes: int = PART_BYTES) -> list[Path]:
    """``path`` into ``out`` as ``NAME.part-KofN`` files of at most ``part_bytes``."""
    size = path.stat().st_size
    n = max(1, -(-size // part_bytes))
    parts = []
    with open(path, "rb") as f:
        for k in range(1, n + 1):
            part = out / f"{path.name}.part-{k}of{n}"
            with open(part, "wb") as g:
                g.write(f.read(part_bytes))
            parts.append(part)
    return parts


def put(path: Path, out: Path, part_bytes: int = PART_BYTES) -> list[Path]:
    """``path`` into ``out``: whole where it fits in one part, else split."""
    out.mkdir(parents=True, exist_ok=True)
    if path.stat().st_size <= part_bytes:
        target = out / path.name
        shutil.copyfile(path, target)
        return [target]
    return split_file(path, out, part_bytes)


def find_parts(folder: Path, name: str) -> list[Path] | None:
    """The complete set of ``name.part-KofN`` in ``folder`` (K = 1..N) whose files are
    the newest; ``None`` where no set is complete. Sets of other N (left from an
    earlier run) are never mixed in."""
    sets: dict[int, dict[int, Path]] = {}
    for p in folder.iterdir() if folder.is_dir() else ():
        m = _PART.match(p.name)
        if m and m.group("name") == name and p.is_file():
            sets.setdefault(int(m.group("n")), {})[int(m.group("k"))] = p
    complete = [
        [parts[k] for k in range(1, n + 1)]
        for n, parts in sets.items()
        if n >= 1 and set(parts) == set(range(1, n + 1))
    ]
    if not complete:
        return None
    return max(complete, key=lambda ps: max(p.stat().st_mtime for p in ps))


def get(folder: Path, name: str, dest: Path) -> bool:
    """``folder/name``, or its parts joined, copied to ``dest``; false where neither."""
    whole = folder / name
    if whole.is_file():
        shutil.copyfile(whole, dest)
        return True
    parts = find_parts(folder, name)
    if parts is None:
        return False
    with open(dest, "wb") as g:
        for p in parts:
            with open(p, "rb") as f:
                shutil.copyfileobj(f, g)
    return True


# --------------------------------------------------------------------------------------
# The cache
# --------------------------------------------------------------------------------------
def _entry_key(name: str) -> str:
    """The key of a cache file (``KEY-cache``, ``KEY-atime``): its entry."""
    return re.sub(r"-(cache|atime)$", "", name)


def cache_entries(cache: Path) -> list[tuple[float, int, list[Path]]]:
    """``[(last use, bytes, files)]`` per entry of ``cache``, the most recent first.
    The last use is the newest access or modification time of the entry's files (a
    restored entry that was read again counts as used)."""
    groups: dict[str, list[Path]] = {}
    for p in sorted(cache.iterdir()) if cache.is_dir() else ():
        if p.is_file() and not p.is_symlink():
            groups.setdefault(_entry_key(p.name), []).append(p)
    entries = []
    for files in groups.values():
        stats = [f.stat() for f in files]
        used = max(max(s.st_atime, s.st_mtime) for s in stats)
        entries.append((used, sum(s.st_size for s in stats), files))
    entries.sort(key=lambda e: (-e[0], e[2][0].name))
    return entries


def select_entries(entries, max_bytes: int) -> list[tuple[float, int, list[Path]]]:
    """The most recent entries that fit in ``max_bytes`` together (one that does not
    fit is skipped, and smaller older ones may still go)."""
    chosen, total = [], 0
    for entry in entries:
        if total + entry[1] <= max_bytes:
            chosen.append(entry)
            total += entry[1]
    return chosen


def tree_bytes(tree: Path, skip: Sequence[Path] = ()) -> int:
    """Bytes of the files under ``tree`` (what travels), without ``.git``, ``.venv``,
    ``__pycache__`` (none of which travel) and the paths in ``skip``."""
    skipped = {os.path.abspath(p) for p in skip}
    total = 0
    for base, dirs, names in os.walk(tree):
        dirs[:] = [d for d in dirs if d not in (".git", ".venv", "__pycache__")]
        for n in names:
            path = os.path.abspath(os.path.join(base, n))
            if path not in skipped and not os.path.islink(path):
                total += os.path.getsize(path)
    return total


def auto_budget(tree: Path, out: Path, carried: Path) -> int:
    """The bytes the cache may take: at most :data:`CACHE_CAP_BYTES`, and what the
    next run's carried tree leaves of :data:`CARRY_LIMIT_BYTES` (less a margin). That
    tree is this one with the old cache parts gone and the archives now in ``out``
    (``*.tgz`` and their parts, copied into ``carried``) in place of their namesakes."""
    old = [p for p in carried.iterdir() if _is_cache_part(p.name)] if carried.is_dir() else []
    coming = [p for p in out.iterdir() if _is_archive(p.name)] if out.is_dir() else []
    replaced = [carried / p.name for p in coming if (carried / p.name).exists()]
    tree_now = tree_bytes(tree, skip=old + replaced)
    room = CARRY_LIMIT_BYTES - CARRY_MARGIN_BYTES - tree_now - sum(p.stat().st_size for p in coming)
    return max(0, min(CACHE_CAP_BYTES, room))


def _is_cache_part(name: str) -> bool:
    m = _PART.match(name)
    return bool(m) and m.group("name") == CACHE_NAME


def _is_archive(name: str) -> bool:
    m = _PART.match(name)
    base = m.group("name") if m else name
    return base.endswith(".tgz") and base != CACHE_NAME


def pack_cache(
    cache: Path,
    out: Path,
    max_bytes: int,
    part_bytes: int = PART_BYTES,
    max_files: int = MAX_FILES,
) -> list[Path]:
    """The most recently used entries of ``cache`` within ``max_bytes`` (and within the
    parts that ``max_files`` leaves room for beside ``out``'s files) as
    ``out/jaxcache.tgz.part-KofN``; returns the parts (none where nothing fits)."""
    out.mkdir(parents=True, exist_ok=True)
    for old in out.iterdir():
        if _is_cache_part(old.name):
            old.unlink()
    free = max_files - sum(1 for p in out.iterdir() if p.is_file())
    budget = min(max_bytes, free * part_bytes)
    entries = cache_entries(cache)
    total = sum(e[1] for e in entries)
    chosen = select_entries(entries, budget)
    while chosen:
        with tempfile.TemporaryDirectory() as tmp:
            archive = Path(tmp) / CACHE_NAME
            with tarfile.open(archive, "w:gz", compresslevel=1) as tar:
                for used, _, files in chosen:
                    for f in files:
                        # The last use as the member's time: restored, the entry keeps
                        # its place in the order of use.
                        info = tar.gettarinfo(f, arcname=f.name)
                        info.mtime = int(used)
                        with open(f, "rb") as data:
                            tar.addfile(info, data)
            if -(-archive.stat().st_size // part_bytes) <= free:
                parts = split_file(archive, out, part_bytes)
                size = sum(e[1] for e in chosen)
                say(
                    f"packed {len(chosen)} of {len(entries)} cache entries ({size / 1e6:.1f} "
                    f"of {total / 1e6:.1f} MB; budget {max_bytes / 1e6:.1f} MB) into "
                    f"{len(parts)} part(s) in {out}"
                )
                return parts
        chosen = chosen[:-1]  # (gzip made it larger: drop the oldest)
    say(
        f"packed no cache entries ({len(entries)} of {total / 1e6:.1f} MB; budget "
        f"{budget / 1e6:.1f} MB, {free} file(s) free in {out})"
    )
    return []


def _safe_members(tar: tarfile.TarFile) -> list[tarfile.TarInfo]:
    members = tar.getmembers()
    for m in members:
        if not m.isfile() or "/" in m.name or m.name in ("", ".", ".."):
            raise ValueError(f"unexpected member {m.name!r}")
    return members


def restore_cache(folder: Path, cache: Path) -> int:
    """Extracts the newest complete set of ``folder/jaxcache.tgz.part-*`` into
    ``cache``; returns the files written. The archive is read whole (each member's
    data, so gzip's CRC and length) before any file is written: a damaged set writes
    nothing and is one line."""
    parts = find_parts(folder, CACHE_NAME)
    if parts is None:
        found = (
            [p.name for p in folder.iterdir() if _is_cache_part(p.name)] if folder.is_dir() else []
        )
        say(
            f"no complete {CACHE_NAME} parts in {folder}"
            + (f" (found {', '.join(sorted(found))})" if found else "")
            + "; the cache starts empty"
        )
        return 0
    data = b"".join(p.read_bytes() for p in parts)
    try:
        with tarfile.open(fileobj=io.BytesIO(data), mode="r:gz") as tar:
            members = _safe_members(tar)
            blobs = [(m, tar.extractfile(m).read()) for m in members]
    except (tarfile.TarError, OSError, EOFError, ValueError) as err:
        say(f"{parts[0].name} .. {parts[-1].name}: damaged ({err}); the cache starts empty")
        return 0
    cache.mkdir(parents=True, exist_ok=True)
    written = 0
    for m, blob in blobs:
        target = cache / m.name
        if target.exists():
            continue
        tmp = cache / f".{m.name}.restore.tmp"
        tmp.write_bytes(blob)
        os.utime(tmp, (m.mtime, m.mtime))
        os.replace(tmp, target)
        written += 1
    say(f"restored {written} cache files ({len(data) / 1e6:.1f} MB packed) into {cache}")
    return written


# --------------------------------------------------------------------------------------
# The command line
# --------------------------------------------------------------------------------------
def _bytes(text: str) -> int:
    value = int(float(text))
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive number of bytes, got {text!r}")
    return value


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="card_files", description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("put", help="a file into DIR, whole or in parts")
    p.add_argument("file", type=Path)
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--part-bytes", type=_bytes, default=PART_BYTES)
    p = sub.add_parser("get", help="DIR/NAME, or its parts joined, to FILE")
    p.add_argument("name")
    p.add_argument("--from", dest="folder", type=Path, required=True)
    p.add_argument("--to", type=Path, required=True)
    p = sub.add_parser("pack-cache", help="the cache's newest entries as parts in DIR")
    p.add_argument("--cache", type=Path, required=True)
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--max-bytes", default="auto", help="bytes, or auto (default)")
    p.add_argument("--part-bytes", type=_bytes, default=PART_BYTES)
    p.add_argument("--max-files", type=int, default=MAX_FILES)
    p.add_argument("--tree", type=Path, default=Path("."), help="the tree that travels")
    p.add_argument("--carried", type=Path, default=Path(".ab"), help="where parts go back")
    p = sub.add_parser("restore-cache", help="the newest complete parts into the cache")
    p.add_argument("--from", dest="folder", type=Path, required=True)
    p.add_argument("--cache", type=Path, required=True)
    args = parser.parse_args(argv)
    if args.command == "put":
        for path in put(args.file, args.out, args.part_bytes):
            print(path)
        return 0
    if args.command == "get":
        return 0 if get(args.folder, args.name, args.to) else 1
    if args.command == "pack-cache":
        if args.max_bytes == "auto":
            budget = auto_budget(args.tree, args.out, args.carried)
        else:
            budget = _bytes(args.max_bytes)
        pack_cache(args.cache, args.out, budget, args.part_bytes, args.max_files)
        return 0
    restore_cache(args.folder, args.cache)
    return 0


if __name__ == "__main__":
    sys.exit(main())
