"""What travels to and from a card (``benchmarks/probes/card_files.py`` through
``gpu_run.sh cache-pack`` / ``cache-restore``): the JAX cache packed newest first
under its budget, in parts of at most 15 MB and no more files than ``$OUT`` has room
for; restored whole or not at all; archives split and joined. A fake cache of random
bytes stands in for JAX's, a temporary folder for the card's working tree and ``$OUT``.
"""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest

from into_jax_benchmarks.probes import card_files

ROOT = Path(__file__).resolve().parent.parent
SCRIPT = ROOT / "benchmarks" / "probes" / "gpu_run.sh"
MB = 1_000_000


def _fake_cache(folder: Path, sizes_mb) -> dict[str, bytes]:
    """Entries of ``sizes_mb`` MB, the first the most recently used."""
    folder.mkdir(parents=True)
    blobs = {}
    for i, size in enumerate(sizes_mb):
        name = f"jit_program_{i}-cache"
        blobs[name] = os.urandom(int(size * MB))
        (folder / name).write_bytes(blobs[name])
        used = 1_700_000_000 - 1000 * i
        os.utime(folder / name, (used, used))
    return blobs


def _sh(mode: str, tree: Path, out: Path, cache: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "OUT": str(out), "INTO_JAX_CACHE_DIR": str(cache)}
    return subprocess.run(
        ["bash", str(SCRIPT), mode], cwd=tree, env=env, capture_output=True, text=True, timeout=120
    )


@pytest.fixture
def card(tmp_path):
    """A card's working tree (a 5 MB stand-in for the wheels, ``.ab``), an empty
    ``$OUT``, a cache of entries 12, 9, 6 and 3 MB (newest first)."""
    tree, out = tmp_path / "tree", tmp_path / "out"
    (tree / ".whl").mkdir(parents=True)
    (tree / ".whl" / "wheels.whl").write_bytes(b"w" * 5 * MB)
    (tree / ".ab").mkdir()
    out.mkdir()
    blobs = _fake_cache(tmp_path / "cache", [12, 9, 6, 3])
    return tree, out, tmp_path / "cache", blobs


def test_the_cache_comes_back_in_parts_and_is_restored_before_a_run(card, tmp_path):
    tree, out, cache, blobs = card
    done = _sh("cache-pack", tree, out, cache)
    assert done.returncode == 0, done.stderr
    # Newest first within 25 MB: 12 + 9 (+ 6 would pass it) + 3.
    assert "packed 3 of 4 cache entries (24.0 of 30.0 MB; budget 25.0 MB)" in done.stderr
    parts = sorted(p.name for p in out.iterdir())
    assert parts == ["jaxcache.tgz.part-1of2", "jaxcache.tgz.part-2of2"]
    assert all((out / p).stat().st_size <= card_files.PART_BYTES for p in parts)
    # Copied into the carried folder beside an older set of other parts (never mixed).
    for name in ("jaxcache.tgz.part-1of3", "jaxcache.tgz.part-2of3"):
        (tree / ".ab" / name).write_bytes(b"old")
        os.utime(tree / ".ab" / name, (1, 1))
    for p in parts:
        (tree / ".ab" / p).write_bytes((out / p).read_bytes())
    fresh = tmp_path / "fresh"
    done = _sh("cache-restore", tree, out, fresh)
    assert done.returncode == 0 and "restored 3 cache files" in done.stderr, done.stderr
    assert {p.name: p.read_bytes() for p in fresh.iterdir()} == {
        k: v for k, v in blobs.items() if not k.startswith("jit_program_2")
    }
    # Each entry keeps its last use, so the next pack orders them as this one did.
    assert (fresh / "jit_program_0-cache").stat().st_mtime == 1_700_000_000


def test_the_parts_fit_the_files_out_has_room_for(card):
    tree, out, cache, _ = card
    for i in range(7):  # the log and the results: one file left of the 8
        (out / f"r{i}.log").write_text("x")
    done = _sh("cache-pack", tree, out, cache)
    # 15 MB in one part: 12 + 3 is 15 MB of data, over it with the archive's headers,
    # so the newest entry alone.
    assert "packed 1 of 4 cache entries (12.0 of 30.0 MB" in done.stderr, done.stderr
    assert sorted(p.name for p in out.iterdir() if "jaxcache" in p.name) == [
        "jaxcache.tgz.part-1of1"
    ]
    assert len(list(out.iterdir())) == card_files.MAX_FILES


def test_a_damaged_or_missing_cache_restores_nothing(card, tmp_path):
    tree, out, cache, _ = card
    assert _sh("cache-pack", tree, out, cache).returncode == 0
    for p in out.iterdir():
        (tree / ".ab" / p.name).write_bytes(p.read_bytes())
    last = tree / ".ab" / "jaxcache.tgz.part-2of2"
    last.write_bytes(last.read_bytes()[:-1000])  # a transfer cut short
    done = _sh("cache-restore", tree, out, tmp_path / "c1")
    assert done.returncode == 0
    lines = [line for line in done.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "damaged" in lines[0] and "the cache starts empty" in lines[0]
    assert not (tmp_path / "c1").exists() or not list((tmp_path / "c1").iterdir())
    last.unlink()  # a part missing
    done = _sh("cache-restore", tree, out, tmp_path / "c2")
    assert "no complete jaxcache.tgz parts" in done.stderr and "part-1of2" in done.stderr


def test_the_budget_is_what_the_carried_tree_leaves(card):
    tree, out, _, _ = card
    (tree / ".whl" / "big.whl").write_bytes(b"w" * 40 * MB)
    (out / "table_gpu.tgz").write_bytes(b"r" * 6 * MB)  # carried next time, in .ab
    (tree / ".ab" / "table_gpu.tgz").write_bytes(b"r" * 4 * MB)  # which it replaces
    (tree / ".ab" / "jaxcache.tgz.part-1of1").write_bytes(b"c" * 20 * MB)  # replaced too
    budget = card_files.auto_budget(tree, out, tree / ".ab")
    room = card_files.CARRY_LIMIT_BYTES - card_files.CARRY_MARGIN_BYTES - 45 * MB - 6 * MB
    assert budget == room < card_files.CACHE_CAP_BYTES


def test_an_archive_over_a_part_is_split_and_joined(tmp_path):
    data = os.urandom(2500)
    (tmp_path / "a.tgz").write_bytes(data)
    out = tmp_path / "out"
    parts = card_files.put(tmp_path / "a.tgz", out, part_bytes=1000)
    assert [p.name for p in parts] == [f"a.tgz.part-{k}of3" for k in (1, 2, 3)]
    assert card_files.get(out, "a.tgz", tmp_path / "joined.tgz")
    assert (tmp_path / "joined.tgz").read_bytes() == data
    assert card_files.put(tmp_path / "a.tgz", tmp_path / "w", part_bytes=5000)[0].name == "a.tgz"
    assert card_files.get(tmp_path / "w", "a.tgz", tmp_path / "whole.tgz")
    assert not card_files.get(tmp_path / "w", "b.tgz", tmp_path / "none.tgz")
    (out / "a.tgz.part-2of3").unlink()
    assert card_files.find_parts(out, "a.tgz") is None
