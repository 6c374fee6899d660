"""``into_jax_benchmarks.perf``'s ratios and ``--json`` summary, on synthetic rows (no timing)."""

import json

from into_jax_benchmarks import perf


def _rows():
    return [
        dict(task="cartpole", what="rollout", K=1, T=75, median_s=0.004, compile_s=1.0),
        dict(task="cartpole", what="backward pass", K=1, T=75, median_s=0.001, compile_s=2.0),
        dict(task="cartpole", what="floor: bare steps", K=8, T=75, median_s=0.010, compile_s=3.0),
        dict(task="cartpole", what="sampler step", K=8, T=75, median_s=0.012, compile_s=4.0),
        dict(task="finger", what="backward pass", K=1, T=50, median_s=0.002, compile_s=1.0),
        dict(task="cartpole", what="rollout + costs", K=3, T=75, median_s=0.020, compile_s=1.0),
        dict(task="cartpole", what="mpc step: into", K=3, T=75, median_s=0.030, compile_s=9.0),
        # No rollout at K = 10: no step/rollout ratio for it.
        dict(task="finger", what="mpc step: into", K=10, T=50, median_s=0.030, compile_s=9.0),
    ]


def test_backward_pass_over_rollout_ratio_and_json_summary(tmp_path):
    rows = _rows()
    values = {(r["task"], r["name"]): r["value"] for r in perf.ratio_values(rows)}
    assert values[("cartpole", "backward pass/rollout")] == 0.001 / 0.004
    assert values[("cartpole", "sampler/floor K=8 T=75")] == 0.012 / 0.010
    # No rollout row for finger: no ratio rather than a wrong one.
    assert ("finger", "backward pass/rollout") not in values
    assert "cartpole: backward pass / rollout: 0.25x" in perf.ratios(rows)
    assert values[("cartpole", "mpc step: into/rollout K=3")] == 0.030 / 0.020
    assert "cartpole: mpc step: into / bare rollout of K=3: 1.50x" in perf.ratios(rows)
    assert not any(task == "finger" and "/rollout K=" in name for task, name in values)

    path = tmp_path / "summary.json"
    perf._write_json(path, perf.summary(dict(jax="x"), rows))
    got = json.loads(path.read_text())
    assert got["meta"] == dict(jax="x")
    assert [r["median_s"] for r in got["rows"]] == [r["median_s"] for r in rows]
    assert {(r["task"], r["name"]) for r in got["ratios"]} == set(values)
    assert all("text" not in r for r in got["ratios"])
