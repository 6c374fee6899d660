"""Seeds split over several devices (``into_jax.sharding``, ``into-bench run --devices``).

The multi-device case runs in its own subprocess with
``XLA_FLAGS=--xla_force_host_platform_device_count=4``: XLA reads the flag once, at
backend start, so it must not leak into (or depend on) this test process.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from cli_output import read_records

ROOT = Path(__file__).resolve().parents[1]

# Six seeds over four devices: the batch is padded to eight and the padding dropped.
SCRIPT = textwrap.dedent(
    """
    import json, sys
    import jax
    from into_jax_benchmarks import cli

    assert len(jax.devices()) == 4, jax.devices()
    common = ["run", "--tasks", "cartpole", "--methods", "mppi", "--seeds", "6",
              "--set", "task.horizon=5", "--set", "task.episode_steps=8",
              "--step-timing-calls", "0", "--no-progress"]
    out = sys.argv[1]
    assert cli.main([*common, "--out", out + "/four", "--devices", "4"]) == 0
    assert cli.main([*common, "--out", out + "/one", "--devices", "1"]) == 0
    assert cli.main([*common, "--out", out + "/all"]) == 0   # default: every device
    """
)


@pytest.fixture(scope="module")
def sharded_runs(tmp_path_factory):
    out = tmp_path_factory.mktemp("shard")
    env = {
        **os.environ,
        "XLA_FLAGS": "--xla_force_host_platform_device_count=4",
        "JAX_PLATFORMS": "cpu",
        "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""),
    }
    proc = subprocess.run(
        [sys.executable, "-c", SCRIPT, str(out)],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert proc.returncode == 0, proc.stderr[-4000:]
    return out


@pytest.mark.slow
def test_shard_over_four_devices_matches_one_device(sharded_runs):
    four, one = read_records(sharded_runs / "four"), read_records(sharded_runs / "one")
    assert [r["seed"] for r in four] == [r["seed"] for r in one] == list(range(6))
    assert {r["num_devices"] for r in four} == {4}
    assert {r["num_devices"] for r in one} == {1}
    for a, b in zip(four, one, strict=True):
        assert a["steps"] == b["steps"]
        assert a["success"] == b["success"]
        # Same per-seed programs; only XLA's batching of 2 vs 6 seeds differs.
        assert a["cost"] == pytest.approx(b["cost"], rel=1e-5, abs=1e-6)


@pytest.mark.slow
def test_shard_default_uses_every_device_and_records_it(sharded_runs):
    recs = read_records(sharded_runs / "all")
    assert {r["num_devices"] for r in recs} == {4}
    manifest = json.loads((sharded_runs / "all" / "manifest.json").read_text())
    assert manifest["num_devices_used"] == 4
    assert len(manifest["devices_used"]) == 4
    four = read_records(sharded_runs / "four")
    assert [r["cost"] for r in recs] == [r["cost"] for r in four]


def test_shard_bad_device_count_exits_2(tmp_path, capsys):
    from into_jax_benchmarks import cli

    with pytest.raises(SystemExit) as err:
        cli.main(
            [
                "run",
                "--tasks",
                "cartpole",
                "--methods",
                "mppi",
                "--seeds",
                "1",
                "--out",
                str(tmp_path / "x"),
                "--devices",
                "99",
                "--no-progress",
            ]
        )
    assert err.value.code == 2
    assert "--devices: must be in 1..1" in capsys.readouterr().err


def test_shard_library_rejects_bad_devices():
    from into_jax import sharding

    with pytest.raises(ValueError, match="devices: must be in 1..1"):
        sharding.resolve_devices(2)
    with pytest.raises(TypeError, match="devices"):
        sharding.resolve_devices("gpu")
    assert sharding.padded_size(6, 4) == 8
    assert sharding.padded_size(8, 4) == 8
