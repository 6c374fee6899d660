"""``into-bench table`` and ``plot`` (``into_jax_benchmarks.report``): Table I beside the
paper's, the claims, the bootstrap comparisons and who decided the steps, on the
committed ``tests/data/small_results``; tables and plots written onto special files
and over their own inputs."""

from __future__ import annotations

import argparse
import json
import os
import stat
import threading
from pathlib import Path

import pytest
from cli_output import error_line, read_records

from into_jax_benchmarks import cli, report

DATA = Path(__file__).parent / "data" / "small_results"

pytestmark = pytest.mark.usefixtures("cli_cache_dir")


def test_table(tmp_path, capsys):
    md = tmp_path / "table.md"
    assert cli.main(["table", str(DATA), "--out", str(md)]) == 0
    text = capsys.readouterr().out
    assert md.read_text().strip() == text.strip()
    assert "## Table I (ours)" in text
    assert "Table I of the paper" in text and "NOT our results" in text
    for ref in ("6.69e+03", "1.45e+08", "2.12e+11", "8.79e+05", "11.376", "33.13"):
        assert ref in text
    for method in ("Ours (InTO)", "MPPI", "Naive", "iLQG"):
        assert method in text
    claims = text.split("qualitative claims")[-1]
    assert claims.count("| **") == 6
    assert "**not measured**" in claims  # the small results have cartpole only
    verdicts = dict((c, v) for c, v, _ in report.claims(report.summarize(read_records(DATA))))
    assert verdicts["iLQG fails (0 %) the three contact tasks"] == report.UNMEASURED
    assert verdicts["iLQG is best on cartpole (lowest cost)"] in (report.HOLDS, report.FAILS)


def test_table_of_several_folders_joins_them_and_refuses_a_repeated_episode(tmp_path, capsys):
    # A second folder with the same episodes under another task name joins the table;
    # the same episodes in two folders are refused (exit 2, naming both folders).
    other = tmp_path / "other"
    other.mkdir()
    lines = (DATA / "results.jsonl").read_text().splitlines()
    renamed = [json.dumps({**json.loads(line), "task": "push_object"}) for line in lines]
    (other / "results.jsonl").write_text("\n".join(renamed) + "\n")
    assert cli.main(["table", str(DATA), str(other), str(DATA)]) == 0
    text = capsys.readouterr().out
    claims = text.split("qualitative claims")[-1]
    assert "push_object" in claims and "cartpole" in claims
    copy = tmp_path / "copy"
    copy.mkdir()
    (copy / "results.jsonl").write_text((DATA / "results.jsonl").read_text())
    with pytest.raises(SystemExit) as e:
        cli.main(["table", str(DATA), str(copy)])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert str(copy) in err and str(DATA) in err and "seed 0" in err


def test_table_missing_dir(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        cli.main(["table", str(tmp_path)])
    assert e.value.code == 2
    assert "results.jsonl" in capsys.readouterr().err


def test_plot(tmp_path):
    pytest.importorskip("matplotlib")
    assert cli.main(["plot", str(DATA), "--out", str(tmp_path / "plots")]) == 0
    names = {"cost.png", "success.png", "planning_time.png", "cost_curve.png"}
    assert {p.name for p in (tmp_path / "plots").iterdir()} == names
    for name in names:
        data = (tmp_path / "plots" / name).read_bytes()
        assert len(data) > 1000 and data[:8] == b"\x89PNG\r\n\x1a\n"


def test_claim_verdicts_need_every_task_to_hold_outright():
    from into_jax_benchmarks import report

    tasks_all = report.TASK_ORDER
    assert report._verdict(True, list(tasks_all), tasks_all) == report.HOLDS
    assert report._verdict(True, ["cartpole"], tasks_all) == report.PARTIAL
    assert report._verdict(False, ["cartpole"], tasks_all) == report.FAILS


# -- never writing over what is not ours --------------------------------------------------
def test_table_out_writes_into_a_fifo_and_leaves_it_a_fifo(tmp_path, capsys):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    # Nobody reads it: refused at once (no hang), the FIFO left as it is.
    with pytest.raises(SystemExit) as e:
        cli.main(["table", str(DATA), "--out", str(fifo)])
    assert e.value.code == 2
    assert "is a FIFO that nobody reads" in capsys.readouterr().err
    # A reader (and a writer of ours that holds it open until the table is written, so
    # that the reader sees the end only after the table).
    rfd = os.open(fifo, os.O_RDONLY | os.O_NONBLOCK)
    hold = os.open(fifo, os.O_WRONLY)
    os.set_blocking(rfd, True)
    got: list[bytes] = []

    def read():
        while chunk := os.read(rfd, 1 << 16):
            got.append(chunk)

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    try:
        assert cli.main(["table", str(DATA), "--out", str(fifo)]) == 0
    finally:
        os.close(hold)
        reader.join(timeout=30)
        os.close(rfd)
    text = capsys.readouterr().out
    assert b"".join(got) == (text.strip() + "\n").encode()
    assert stat.S_ISFIFO(os.stat(fifo).st_mode) and sorted(tmp_path.iterdir()) == [fifo]


def test_table_out_onto_a_character_device_writes_in_place(tmp_path, capsys):
    """A private copy of /dev/null (where the system allows one): never the real node."""
    node = tmp_path / "null"
    try:
        os.mknod(node, stat.S_IFCHR | 0o666, os.makedev(1, 3))
    except (PermissionError, OSError) as err:
        pytest.skip(f"cannot make a device node here: {err}")
    rdev = os.stat(node).st_rdev
    assert cli.main(["table", str(DATA), "--out", str(node)]) == 0
    assert "## Table I (ours)" in capsys.readouterr().out
    st = os.stat(node)
    assert stat.S_ISCHR(st.st_mode) and st.st_rdev == rdev
    assert sorted(tmp_path.iterdir()) == [node]  # no temporary file left


def test_plot_leaves_a_fifo_in_its_folder_as_it_is(tmp_path, capsys):
    pytest.importorskip("matplotlib")
    os.mkfifo(tmp_path / "cost.png")  # nobody reads it
    assert cli.main(["plot", str(DATA), "--out", str(tmp_path)]) == 1
    line = error_line(capsys.readouterr().err)
    assert line == (
        f"into-bench plot: error: cannot write {tmp_path / 'cost.png'}: is a FIFO that nobody "
        "reads (left as it is)"
    )
    assert stat.S_ISFIFO(os.stat(tmp_path / "cost.png").st_mode)


# -- one folder, however spelt ------------------------------------------------------------
def test_two_spellings_of_one_folder_are_one_folder(tmp_path, capsys):
    assert cli.main(["table", str(DATA)]) == 0
    alone = capsys.readouterr().out
    link = tmp_path / "link"
    link.symlink_to(DATA)
    spellings = [
        str(DATA),
        str(DATA) + "/",
        os.path.relpath(DATA),
        str(DATA / "." / "parts" / ".."),
        str(link),
    ]
    assert cli.main(["table", *spellings]) == 0
    assert capsys.readouterr().out == alone
    # Writing the table over one of its inputs is refused, however spelt.
    with pytest.raises(SystemExit) as e:
        cli.main(["table", str(link) + "/", "--out", str(DATA / "results.jsonl")])
    assert e.value.code == 2
    assert "is an input of the table" in capsys.readouterr().err


# -- the intervals and decisions ---------------------------------------------------------
def _rows(costs_a, ok_a, costs_b, ok_b, seeds_b=None):
    from into_jax_benchmarks import report

    def recs(label, costs, ok, seeds):
        return [
            dict(task="cartpole", method="into", label=label, seed=s, cost=c, success=o)
            for s, c, o in zip(seeds, costs, ok, strict=True)
        ]

    seeds_a = list(range(len(costs_a)))
    stats = report.summarize(
        recs("into", costs_a, ok_a, seeds_a)
        + recs("mppi", costs_b, ok_b, seeds_b if seeds_b is not None else seeds_a)
    )
    return stats[("cartpole", "into")], stats[("cartpole", "mppi")]


def test_bootstrap_comparison_pairs_seeds_and_brackets_the_estimate():
    from into_jax_benchmarks import report

    # a is half of b on every seed: the paired ratio is exactly 0.5 in every resample.
    a, b = _rows([1.0, 2.0, 3.0, 4.0], [True] * 4, [2.0, 4.0, 6.0, 8.0], [True] * 4)
    c = report.bootstrap_comparison(a, b)
    assert c["paired"] and c["ratio"] == pytest.approx(0.5)
    assert c["ratio_ci"] == pytest.approx((0.5, 0.5))
    assert c["d_success"] == 0 and c["d_success_ci"] == (0.0, 0.0)
    assert report.comparison_verdict(c) == "better"
    # Success first: 4/4 against 0/4 is better whatever the cost.
    a, b = _rows([9.0] * 4, [True] * 4, [1.0] * 4, [False] * 4)
    c = report.bootstrap_comparison(a, b)
    assert c["d_success"] == 100 and c["d_success_ci"][0] == 100
    assert report.comparison_verdict(c) == "better"
    # Overlapping, noisy costs on other seeds: unpaired, and no difference shown.
    a, b = _rows([1.0, 5.0, 2.0, 6.0], [True] * 4, [2.0, 4.0, 1.0, 6.0], [True] * 4, [7, 8, 9, 10])
    c = report.bootstrap_comparison(a, b)
    assert not c["paired"]
    lo, hi = c["ratio_ci"]
    assert lo < c["ratio"] < hi and lo < 1 < hi
    assert report.comparison_verdict(c) == "no difference shown"


def test_table_filters_seeds_and_renders_decisions(tmp_path):
    from into_jax_benchmarks import report

    base = dict(
        task="cartpole", method="into", label="into", success=True, cost=1.0, planning_time_s=1.0
    )
    decided = dict(
        ess_median=1.0,
        won_by_previous_frac=0.25,
        won_by_ilqg_frac=0.75,
        won_by_q_frac=0.0,
        won_by_c_frac=0.0,
        pick_changed_frac=0.5,
        kl_share_median=0.4,
        beta_median=1e-3,
    )
    records = [dict(base, seed=s, **decided) for s in (0, 1, 100)]
    records += [dict(base, label="mppi", method="mppi", seed=s, cost=3.0) for s in (0, 1, 100)]
    text = report.full_report(records)
    assert "## Who decided the samplers' steps" in text
    assert "| Cartpole | into |  | 1 | 0.25 | 0.75 | 0.00 | 0.00 | 0.50 | 0.40 | 0.001 |" in text
    assert (
        "| Cartpole | mppi | 3 / 3 paired | +0 [+0, +0] | 0.333 [0.333, 0.333] | better |" in text
    )
    assert cli.seed_ranges("0-1,100") == frozenset({0, 1, 100})
    with pytest.raises(argparse.ArgumentTypeError, match="seed ranges"):
        cli.seed_ranges("0-x")
    with pytest.raises(argparse.ArgumentTypeError, match="A <= B"):
        cli.seed_ranges("5-1")


def test_quick_table_marks_times_of_a_shared_program():
    records = read_records(DATA)
    assert "(shared)" not in report.quick_table(records)
    shared = report.quick_table([dict(r, batched_variants=3) for r in records])
    rows = [line for line in shared.splitlines() if line.startswith("| ") and "Task" not in line]
    assert rows and all(line.count("(shared)") == 2 for line in rows)
    assert "one program ran up to 3 methods together" in shared


def _cartpole(label, costs, ok=None):
    ok = [True] * len(costs) if ok is None else ok
    return [
        dict(task="cartpole", method=label.split("[")[0], label=label, seed=s, cost=c, success=o)
        | {"num_samples": 3}
        for s, (c, o) in enumerate(zip(costs, ok, strict=True))
    ]


def test_claims_read_a_tie_as_a_tie():
    def verdict(ilqg, into, mppi_ok=False):
        recs = _cartpole("ilqg", ilqg) + _cartpole("into", into)
        recs += _cartpole("mppi", [9e6] * len(into), [mppi_ok] * len(into))
        found = {c: (v, e) for c, v, e in report.claims(report.summarize(recs))}
        return found["iLQG is best on cartpole (lowest cost)"]

    seeds = [1.70e6, 1.75e6, 1.80e6, 1.85e6, 1.77e6, 1.79e6]
    # The card's cartpole: iLQG and InTO equal on every seed.
    v, ev = verdict(seeds, seeds)
    assert v == report.TIES and "ties with into (equal cost)" in ev
    # Apart by rounding only, or by a paired difference whose interval holds 1.
    assert verdict(seeds, [c * (1 + 1e-7) for c in seeds])[0] == report.TIES
    noisy = [c * f for c, f in zip(seeds, [1.01, 0.99, 1.02, 0.98, 1.0, 1.0], strict=True)]
    v, ev = verdict(seeds, noisy)
    assert v == report.TIES and "ties with into (cost x" in ev and "paired)" in ev
    # Cheaper on every seed: holds; dearer on every seed: does not hold.
    assert verdict(seeds, [c * 1.05 for c in seeds])[0] == report.HOLDS
    assert verdict(seeds, [c * 0.95 for c in seeds])[0] == report.FAILS
    # Success first: a method that succeeds more often is better at any cost.
    assert verdict(seeds, [c * 1.05 for c in seeds], mppi_ok=True)[0] == report.HOLDS
    rows = report.summarize(_cartpole("a", seeds) + _cartpole("b", [1.0] * 6, [False] * 6))
    assert report.versus(rows[("cartpole", "a")], rows[("cartpole", "b")])[0] == "better"
    assert report.versus(rows[("cartpole", "b")], rows[("cartpole", "a")])[0] == "worse"


def test_a_beats_claim_with_a_tie_reads_ties():
    recs = _cartpole("into", [1.0, 2.0, 3.0, 4.0]) + _cartpole("mppi", [1.0, 2.0, 3.0, 4.0])
    found = {c: (v, e) for c, v, e in report.claims(report.summarize(recs))}
    v, ev = found["InTO (into) beats MPPI on every task (cost), with fewer samples"]
    assert v == report.TIES_PARTIAL and "(a tie)" in ev
    assert report._verdict(True, list(report.TASK_ORDER), report.TASK_ORDER, tie=True) == "ties"
    assert report._verdict(False, ["cartpole"], report.TASK_ORDER, tie=True) == report.FAILS
