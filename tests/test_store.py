"""The results folder's files (``into_jax_benchmarks.store``): atomic writes that keep
links and modes, unique temporary names (only stale ones removed), a corrupt manifest
kept beside the new one."""

from __future__ import annotations

import json
import os
import stat
import subprocess
import sys

import pytest

from into_jax_benchmarks import cli

pytestmark = pytest.mark.usefixtures("cli_cache_dir")


def test_atomic_write_keeps_links_and_modes_and_refuses_folders(tmp_path):
    target = tmp_path / "real.md"
    target.write_text("old")
    target.chmod(0o600)
    link = tmp_path / "link.md"
    link.symlink_to(target)
    cli.atomic_write(link, "new")
    assert link.is_symlink() and target.read_text() == "new"
    assert stat.S_IMODE(target.stat().st_mode) == 0o600
    folder = tmp_path / "folder"
    folder.mkdir()
    with pytest.raises(IsADirectoryError, match="is a folder, not a file"):
        cli.atomic_write(folder, "x")
    assert folder.is_dir() and not list(folder.iterdir())
    assert sorted(p.name for p in tmp_path.iterdir()) == ["folder", "link.md", "real.md"]


def test_temporary_names_are_unique_and_only_stale_ones_are_removed(tmp_path):
    target = tmp_path / "results.jsonl"
    names = {cli.tmp_name(target).name for _ in range(50)}
    assert len(names) == 50
    assert all(n.startswith(f"results.jsonl.{os.getpid()}.") and n.endswith(".tmp") for n in names)
    cli.atomic_write(target, "x\n")
    assert target.read_text() == "x\n" and not list(tmp_path.glob("*.tmp"))

    live = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    try:
        files = {
            "live": tmp_path / f"a.jsonl.{live.pid}.0123abcd.tmp",
            "dead": tmp_path / f"a.jsonl.{dead.pid}.0123abcd.tmp",
            "own": tmp_path / f"a.jsonl.{os.getpid()}.0123abcd.tmp",
            "other": tmp_path / "a.jsonl.tmp",  # no pid: not ours to judge
        }
        for f in files.values():
            f.write_text("partial")
        cli.remove_stale_tmp(tmp_path)
        assert {k for k, f in files.items() if f.exists()} == {"live", "other"}
    finally:
        live.kill()
        live.wait()


def test_corrupt_manifest_is_kept_beside_the_new_one(tmp_path, capsys):
    (tmp_path / "manifest.json").write_text('{"commands": ["into-bench run', encoding="utf-8")
    cli.write_manifest(
        tmp_path,
        {"cartpole__mppi": {"seeds": [0]}},
        ["run"],
        label="cpu",
        seeds=[0],
        devices_used=[],
        step_timing_calls=0,
        cache_dir="",
    )
    kept = list(tmp_path.glob("manifest.json.corrupt-*"))
    assert len(kept) == 1
    assert kept[0].read_text(encoding="utf-8") == '{"commands": ["into-bench run'
    err = capsys.readouterr().err
    assert "manifest.json" in err and kept[0].name in err
    man = json.loads((tmp_path / "manifest.json").read_text(encoding="utf-8"))
    assert man["commands"] == ["into-bench run"]
