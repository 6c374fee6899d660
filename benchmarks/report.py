"""Tables and plots of ``into-bench`` results (one JSON record per episode).

Conventions (the paper's Table I): an entry's **cost** and **time** are the mean over
the *successful* episodes of that (task, method): the total running cost and the
planning time until completion. Where no episode succeeded the paper writes N/A; we
write ``N/A`` too and give the mean over all episodes in parentheses, so tiny or
failed runs still show numbers. ``±`` is the standard deviation over episodes.

An episode's **time** is the method's own: its own MPC step's median times its steps
(``own_planning_time_s``) where the run timed it (``--step-timing-calls``), else its
episode program's wall time per loop iteration times its steps (``planning_time_s``).
Where several methods shared that program (``--batch-variants``) the latter is the
program's, not the method's: such a time is marked "(shared)".

A claim that one method is best, or beats another, reads a **tie** as a tie
(:func:`versus`): equal success rates, and the 95 % bootstrap interval of the cost
ratio (paired by seed where both ran the same seeds) holds 1, or the mean costs are
equal to a relative 1e-6.
"""

from __future__ import annotations

import io
import math
import statistics
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from into_jax_benchmarks import store

TASK_ORDER = ("cartpole", "finger_spinner", "push_object", "obstacle_avoidance")
TASK_TITLES = {
    "cartpole": "Cartpole",
    "finger_spinner": "Finger-Spinner",
    "push_object": "Push Object",
    "obstacle_avoidance": "Obstacle Avoidance",
}
METHOD_ORDER = ("into", "mppi", "naive", "ilqg")  # the paper's Table I columns
# Beyond the paper: rows of the per-method table only (no paper figures to compare).
EXTRA_METHOD_ORDER = ("into-adaptive", "ps", "cem", "gradshoot")
METHOD_TITLES = {
    "into": "Ours (InTO)",
    "mppi": "MPPI",
    "naive": "Naive",
    "ilqg": "iLQG",
    "into-adaptive": "InTO-adaptive",
    "ps": "Predictive sampling",
    "cem": "CEM",
    "gradshoot": "Gradient shooting",
}
CONTACT_TASKS = ("finger_spinner", "push_object", "obstacle_avoidance")

# The paper's own Table I (cost, % success, time in s); None where it says N/A.
# These are the PAPER'S published numbers, for reference only -- not our results.
PAPER_TABLE_I: dict[str, dict[str, tuple[float | None, float, float | None]]] = {
    "cartpole": {
        "into": (6.69e3, 100, 15.05),
        "mppi": (8.20e3, 100, 10.03),
        "naive": (2.07e4, 100, 33.13),
        "ilqg": (2.5e3, 100, 1.84),
    },
    "finger_spinner": {
        "into": (1.45e8, 100, 7.19),
        "mppi": (1.97e8, 100, 7.68),
        "naive": (3.52e8, 100, 10.56),
        "ilqg": (None, 0, None),
    },
    "push_object": {
        "into": (2.12e11, 100, 15.87),
        "mppi": (4.92e11, 100, 73.93),
        "naive": (None, 0, None),
        "ilqg": (None, 0, None),
    },
    "obstacle_avoidance": {
        "into": (6.50e5, 100, 12.95),
        "mppi": (8.79e5, 25, 11.376),
        "naive": (None, 0, None),
        "ilqg": (None, 0, None),
    },
}


# --------------------------------------------------------------------------------------
# Aggregation
# --------------------------------------------------------------------------------------
def _mean_std(values: Sequence[float]) -> tuple[float | None, float | None]:
    vals = [v for v in values if v is not None and math.isfinite(v)]
    if not vals:
        return None, None
    return statistics.fmean(vals), (statistics.pstdev(vals) if len(vals) > 1 else 0.0)


def _first(records: Sequence[dict], field: str) -> Any:
    for r in records:
        if r.get(field) is not None:
            return r[field]
    return None


def summarize(records: Iterable[dict]) -> dict[tuple[str, str], dict[str, Any]]:
    """``{(task, label): stats}`` with success rate, cost and time statistics."""
    groups: dict[tuple[str, str], list[dict]] = {}
    for r in records:
        groups.setdefault((r["task"], r.get("label", r["method"])), []).append(r)
    out = {}
    for key, recs in groups.items():
        ok = [r for r in recs if r.get("success")]
        cost_ok, cost_ok_sd = _mean_std([r.get("cost") for r in ok])
        cost_all, cost_all_sd = _mean_std([r.get("cost") for r in recs])
        time_ok, time_ok_sd = _mean_std([episode_time(r) for r in ok])
        time_all, time_all_sd = _mean_std([episode_time(r) for r in recs])
        out[key] = dict(
            task=key[0],
            label=key[1],
            method=recs[0]["method"],
            n=len(recs),
            successes=len(ok),
            success_rate=100.0 * len(ok) / len(recs),
            cost_ok=cost_ok,
            cost_ok_sd=cost_ok_sd,
            cost_all=cost_all,
            cost_all_sd=cost_all_sd,
            time_ok=time_ok,
            time_ok_sd=time_ok_sd,
            time_all=time_all,
            time_all_sd=time_all_sd,
            time_shared=any(time_is_shared(r) for r in (ok or recs)),
            compile_shared=any((r.get("batched_variants") or 1) > 1 for r in recs),
            median_step_time_s=_first(recs, "median_step_time_s"),
            compile_time_s=_first(recs, "compile_time_s"),
            num_samples=_first(recs, "num_samples"),
            episode_steps=_first(recs, "episode_steps"),
            guard_steps=sum(int(r.get("guard_steps") or 0) for r in recs),
            costs=_first(recs, "costs"),
            # Per seed (cost until completion or the budget, success): for the paired
            # bootstrap intervals of comparisons between methods on the same seeds.
            by_seed={int(r["seed"]): (r.get("cost"), bool(r.get("success"))) for r in recs},
            decisions={k: _median_of(recs, k) for k in DECISION_FIELDS},
        )
    return out


def episode_time(r: dict) -> float | None:
    """An episode's planning time: the method's own step's median times its steps where
    it was timed (``own_planning_time_s``), else its program's share
    (``planning_time_s``)."""
    own = r.get("own_planning_time_s")
    return own if own is not None else r.get("planning_time_s")


def time_is_shared(r: dict) -> bool:
    """:func:`episode_time` is a program's that several methods shared, not the
    method's own (``planning_time_shared``, or ``batched_variants > 1`` in records
    that predate that field)."""
    if r.get("own_planning_time_s") is not None:
        return False
    shared = r.get("planning_time_shared")
    return bool(shared) if shared is not None else (r.get("batched_variants") or 1) > 1


# The per-episode fields that say who decided a sampler's steps (runner.weight_diagnostics).
DECISION_FIELDS = (
    "ess_median",
    "won_by_previous_frac",
    "won_by_ilqg_frac",
    "won_by_q_frac",
    "won_by_c_frac",
    "pick_changed_frac",
    "kl_share_median",
    "beta_median",
)


def _median_of(recs: Sequence[dict], field: str) -> float | None:
    vals = [r[field] for r in recs if r.get(field) is not None and math.isfinite(r[field])]
    return statistics.median(vals) if vals else None


# --------------------------------------------------------------------------------------
# Intervals
# --------------------------------------------------------------------------------------
BOOTSTRAP_RESAMPLES = 10000
BOOTSTRAP_SEED = 0  # the intervals are the same on every rendering


def bootstrap_comparison(a: dict, b: dict) -> dict[str, Any] | None:
    """95 % bootstrap intervals of ``a`` against ``b`` (two :func:`summarize` rows).

    Resampled over seeds, paired where both rows hold the same seeds (the same start
    states and keys), else each row on its own. Returns ``n``, ``paired``, the success
    rate difference ``d_success`` (percentage points) with ``d_success_ci``, and the
    ratio of mean costs over all episodes (until completion or the budget) ``ratio``
    with ``ratio_ci``; ``None`` where a row has no finite cost.
    """
    import numpy as np

    def arrays(row, seeds):
        cost = np.array([row["by_seed"][k][0] for k in seeds], float)
        ok = np.array([row["by_seed"][k][1] for k in seeds], float)
        return cost, ok

    sa, sb = sorted(a["by_seed"]), sorted(b["by_seed"])
    paired = sa == sb
    ca, oa = arrays(a, sa)
    cb, ob = arrays(b, sb)
    if not (np.all(np.isfinite(ca)) and np.all(np.isfinite(cb))) or not len(ca) or not len(cb):
        return None
    rng = np.random.default_rng(BOOTSTRAP_SEED)
    ia = rng.integers(0, len(ca), (BOOTSTRAP_RESAMPLES, len(ca)))
    ib = ia if paired else rng.integers(0, len(cb), (BOOTSTRAP_RESAMPLES, len(cb)))
    d = 100.0 * (oa[ia].mean(1) - ob[ib].mean(1))
    with np.errstate(divide="ignore", invalid="ignore"):
        r = ca[ia].mean(1) / cb[ib].mean(1)
    lo, hi = 2.5, 97.5
    return dict(
        n=(len(ca), len(cb)),
        paired=paired,
        d_success=100.0 * (oa.mean() - ob.mean()),
        d_success_ci=tuple(float(v) for v in np.percentile(d, [lo, hi])),
        ratio=float(ca.mean() / cb.mean()),
        ratio_ci=tuple(float(v) for v in np.nanpercentile(r, [lo, hi])),
    )


def comparison_verdict(c: dict) -> str:
    """``better`` / ``worse`` (than the other row) / ``no difference shown``: success
    first (an interval off 0), then cost (a ratio interval off 1)."""
    lo, hi = c["d_success_ci"]
    if lo > 0:
        return "better"
    if hi < 0:
        return "worse"
    rlo, rhi = c["ratio_ci"]
    if rhi < 1:
        return "better"
    if rlo > 1:
        return "worse"
    return "no difference shown"


def _ci_text(c: dict) -> str:
    dlo, dhi = c["d_success_ci"]
    rlo, rhi = c["ratio_ci"]
    return (
        f"success {c['d_success']:+.0f} pp [{dlo:+.0f}, {dhi:+.0f}], "
        f"cost x{c['ratio']:.3g} [{rlo:.3g}, {rhi:.3g}]"
    )


def comparisons_markdown(stats: dict, reference: str = "into") -> str:
    """Per task, ``reference`` against every other row of the task: the success-rate
    difference and the cost ratio with their 95 % bootstrap intervals, and a verdict."""
    head = ["Task", f"{reference} vs", "Episodes", "Success (pp) [95 %]", "Cost ratio [95 %]"]
    head += ["Verdict"]
    rows = []
    for task, label in _order(stats):
        ref = stats.get((task, reference))
        if ref is None or label == reference:
            continue
        c = bootstrap_comparison(ref, stats[(task, label)])
        if c is None:
            continue
        dlo, dhi = c["d_success_ci"]
        rlo, rhi = c["ratio_ci"]
        n = f"{c['n'][0]} / {c['n'][1]}" + (" paired" if c["paired"] else "")
        success = f"{c['d_success']:+.0f} [{dlo:+.0f}, {dhi:+.0f}]"
        ratio = f"{c['ratio']:.3g} [{rlo:.3g}, {rhi:.3g}]"
        rows.append([_title(task), label, n, success, ratio, comparison_verdict(c)])
    return _markdown_table(head, rows) if rows else ""


def decisions_markdown(stats: dict) -> str:
    """Who decided the sampler's steps, per row (medians over episodes of each
    episode's fraction or median): ESS, which kind of sample carried the largest
    weight, how often the KL/proposal terms moved the pick off ``argmin S``, their
    share of the log-weights' spread, and the ``beta`` used. Empty without such data."""
    keys = [k for k in _order(stats) if stats[k]["decisions"].get("won_by_q_frac") is not None]
    if not keys:
        return ""
    head = ["Task", "Method", "K", "ESS", "Won: previous", "Won: u_iLQG", "Won: q", "Won: C"]
    head += ["KL moved the pick", "KL share", "beta"]
    rows = []

    def f(v, fmt):
        return "" if v is None else format(v, fmt)

    for key in keys:
        s = stats[key]
        d = s["decisions"]
        rows.append(
            [
                _title(s["task"]),
                s["label"],
                "" if s["num_samples"] is None else str(s["num_samples"]),
                f(d["ess_median"], ".3g"),
                f(d["won_by_previous_frac"], ".2f"),
                f(d["won_by_ilqg_frac"], ".2f"),
                f(d["won_by_q_frac"], ".2f"),
                f(d["won_by_c_frac"], ".2f"),
                f(d["pick_changed_frac"], ".2f"),
                f(d["kl_share_median"], ".2f"),
                f(d["beta_median"], ".3g"),
            ]
        )
    return _markdown_table(head, rows)


def paper_reference(task: str, label: str):
    """The paper's Table I entry for a row: plain method labels and ``NAME[paper]``."""
    base = label[: -len("[paper]")] if label.endswith("[paper]") else label
    return PAPER_TABLE_I.get(task, {}).get(base)


def _order(keys: Iterable[tuple[str, str]]) -> list[tuple[str, str]]:
    def rank(key):
        task, label = key
        t = TASK_ORDER.index(task) if task in TASK_ORDER else len(TASK_ORDER)
        base = label.split("[")[0]
        order = METHOD_ORDER + EXTRA_METHOD_ORDER
        m = order.index(base) if base in order else len(order)
        return (t, task, m, "[" in label, label)

    return sorted(keys, key=rank)


# --------------------------------------------------------------------------------------
# Formatting
# --------------------------------------------------------------------------------------
def _num(v: float | None) -> str:
    return "N/A" if v is None else f"{v:.3g}"


def _cost_cell(s: dict) -> str:
    if s["successes"]:
        return f"{s['cost_ok']:.3g} ± {s['cost_ok_sd']:.2g}"
    if s["cost_all"] is None:
        return "N/A"
    return f"N/A (all: {s['cost_all']:.3g} ± {s['cost_all_sd']:.2g})"


SHARED = " (shared)"


def _time_cell(s: dict) -> str:
    mark = SHARED if s.get("time_shared") else ""
    if s["successes"]:
        return f"{s['time_ok']:.3g}{mark}"
    return "N/A" if s["time_all"] is None else f"N/A (all: {s['time_all']:.3g}){mark}"


def _success_cell(s: dict) -> str:
    return f"{s['success_rate']:.0f} ({s['successes']}/{s['n']})"


def _title(task: str) -> str:
    return TASK_TITLES.get(task, task)


def _markdown_table(head: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    """A markdown table: the header ``head`` and one line per list of cells in ``rows``."""
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(cells) + " |" for cells in rows]
    return "\n".join(lines)


def _table_i(tasks: list[str], methods: Sequence[str], cell) -> str:
    head = ["Environment"]
    for m in methods:
        t = METHOD_TITLES.get(m, m)
        head += [f"{t} cost", f"{t} % success", f"{t} time (s)"]
    rows = []
    for task in tasks:
        cells = [_title(task)]
        for m in methods:
            cells += cell(task, m)
        rows.append(cells)
    return _markdown_table(head, rows)


def ours_table_i(stats: dict) -> str:
    """Our results in the paper's Table I layout (plain method labels only)."""
    tasks = [t for t, _ in _order(stats)]
    tasks = list(dict.fromkeys(tasks))
    methods = [m for m in METHOD_ORDER if any((t, m) in stats for t in tasks)]

    def cell(task, m):
        s = stats.get((task, m))
        if s is None:
            return ["—", "—", "—"]
        return [_cost_cell(s), _success_cell(s), _time_cell(s)]

    return _table_i(tasks, methods, cell)


def paper_table_i(tasks: Sequence[str] | None = None) -> str:
    tasks = list(tasks or TASK_ORDER)

    def cell(task, m):
        ref = PAPER_TABLE_I.get(task, {}).get(m)
        if ref is None:
            return ["—", "—", "—"]
        cost, succ, t = ref
        return [_num(cost), f"{succ:g}", "N/A" if t is None else f"{t:g}"]

    return _table_i(
        [t for t in tasks if t in PAPER_TABLE_I] or list(TASK_ORDER), METHOD_ORDER, cell
    )


def long_table(stats: dict) -> str:
    """One row per (task, label): ours beside the paper's figure for that method."""
    head = [
        "Task",
        "Method",
        "K",
        "Cost (ours)",
        "% success (ours)",
        "Time s (ours)",
        "Step ms (median)",
        "Compile s",
        "Guard steps",
        "Paper cost",
        "Paper % success",
        "Paper time s",
    ]
    rows = []
    for key in _order(stats):
        s = stats[key]
        ref = paper_reference(s["task"], s["label"])
        paper = (
            ["", "", ""]
            if ref is None
            else [
                _num(ref[0]),
                f"{ref[1]:g}",
                "N/A" if ref[2] is None else f"{ref[2]:g}",
            ]
        )
        step = s["median_step_time_s"]
        comp = s["compile_time_s"]
        rows.append(
            [
                _title(s["task"]),
                s["label"],
                "" if s["num_samples"] is None else str(s["num_samples"]),
                _cost_cell(s),
                _success_cell(s),
                _time_cell(s),
                "" if step is None else f"{1e3 * step:.3g}",
                "" if comp is None else f"{comp:.3g}" + (SHARED if s["compile_shared"] else ""),
                str(s["guard_steps"]),
                *paper,
            ]
        )
    return _markdown_table(head, rows)


def markdown_table(records: Iterable[dict]) -> str:
    """Our Table I (and a per-variant table when there are ablation labels)."""
    stats = summarize(records)
    parts = []
    if any("[" not in label for _, label in stats):
        parts.append(ours_table_i(stats))
    parts.append(long_table(stats))
    return "\n\n".join(parts)


def quick_table(records: Iterable[dict]) -> str:
    """method | mean cost | success % | median step time | compile time.

    Without a timed single step (``--step-timing-calls 0``), the step time is the
    median over episodes of the batch's planning time per executed step. Where methods
    shared one program (``--batch-variants``) their times are the program's, marked
    "(shared)".
    """
    records = list(records)
    stats = summarize(records)
    per_step: dict[tuple, list[float]] = {}
    group: dict[tuple, int] = {}  # how many methods shared a pair's program
    for r in records:
        key = (r["task"], r["label"])
        group[key] = max(group.get(key, 1), r.get("batched_variants") or 1)
        if r.get("steps"):
            per_step.setdefault(key, []).append(r["planning_time_s"] / r["steps"])
    head = ["Task", "Method", "Mean cost", "% success", "Median step (ms)", "Compile (s)"]
    rows = []
    shared = 0  # the most methods that shared one program
    for key in _order(stats):
        s = stats[key]
        step, comp = s["median_step_time_s"], s["compile_time_s"]
        if step is None and per_step.get((s["task"], s["label"])):
            step = statistics.median(per_step[(s["task"], s["label"])])
        n = group.get((s["task"], s["label"]), 1)
        mark = " (shared)" if n > 1 else ""
        shared = max(shared, n)
        rows.append(
            [
                s["task"],
                s["label"],
                _num(s["cost_all"]),
                f"{s['success_rate']:.0f}",
                "n/a" if step is None else f"{1e3 * step:.3g}{mark}",
                "n/a" if comp is None else f"{comp:.3g}{mark}",
            ]
        )
    table = _markdown_table(head, rows)
    if shared > 1:
        table += (
            f"\n\nShared: one program ran up to {shared} methods together; its step and "
            "compile times are the program's, not each method's (`--no-batch-variants`: "
            "a program each)."
        )
    return table


# --------------------------------------------------------------------------------------
# The paper's qualitative claims
# --------------------------------------------------------------------------------------
HOLDS, FAILS, UNMEASURED = "holds", "does not hold", "not measured"
PARTIAL = "holds where measured"
TIES, TIES_PARTIAL = "ties", "ties where measured"
# Mean costs within this relative difference are equal (float rounding of a sum).
TIE_RTOL = 1e-6


def _verdict(ok: bool, measured: Sequence[str], wanted: Sequence[str], tie: bool = False) -> str:
    """``ok`` over the measured tasks; a claim about tasks not all measured cannot
    hold outright (but one counter-example is enough to fail it). ``tie``: ``ok``
    only because some comparisons were ties (:func:`versus`), none lost."""
    if not ok:
        return FAILS
    complete = all(t in measured for t in wanted)
    if tie:
        return TIES if complete else TIES_PARTIAL
    return HOLDS if complete else PARTIAL


def _row_cost(s: dict) -> float | None:
    """The cost of a row as the table shows it: over successes, else over all."""
    return s["cost_ok"] if s["successes"] else s["cost_all"]


def versus(a: dict, b: dict) -> tuple[str, dict | None]:
    """``("better" | "tie" | "worse", interval)``: row ``a`` against row ``b`` of
    :func:`summarize`.

    Success rate first: the higher wins. At equal rates the cost decides, read as a
    tie where the difference is not shown: the mean costs equal to a relative
    :data:`TIE_RTOL`, or the 95 % bootstrap interval of the ratio of mean costs over
    all episodes (:func:`bootstrap_comparison`, paired by seed where both rows ran the
    same seeds) holding 1. Otherwise the lower cost wins (the interval's side of 1,
    or the point estimate where no interval can be made). ``interval`` is the
    :func:`bootstrap_comparison` used (``None``: none).
    """
    if a["success_rate"] != b["success_rate"]:
        return ("better" if a["success_rate"] > b["success_rate"] else "worse"), None
    ca, cb = _row_cost(a), _row_cost(b)
    if ca is None or cb is None:
        return "tie", None
    if math.isclose(ca, cb, rel_tol=TIE_RTOL):
        return "tie", None
    c = bootstrap_comparison(a, b) if a.get("by_seed") and b.get("by_seed") else None
    if c is not None:
        lo, hi = c["ratio_ci"]
        if lo <= 1.0 <= hi:
            return "tie", c
        return ("better" if hi < 1.0 else "worse"), c
    return ("better" if ca < cb else "worse"), None


def _tie_text(c: dict | None) -> str:
    if c is None:
        return "equal cost"
    lo, hi = c["ratio_ci"]
    paired = ", paired" if c["paired"] else ""
    return f"cost x{c['ratio']:.3g} [{lo:.3g}, {hi:.3g}]{paired}"


def _coverage(measured: Sequence[str], wanted: Sequence[str]) -> str:
    missing = [t for t in wanted if t not in measured]
    return "" if not missing else f"; not measured on {', '.join(missing)}"


def _into_vs_mppi(get, stats: dict, into_label: str) -> list[tuple[str, str, str]]:
    claim = f"InTO ({into_label}) beats MPPI on every task (cost), with fewer samples"
    measured = [t for t in TASK_ORDER if get(t, into_label) and get(t, "mppi")]
    extra = sorted({t for t, _ in stats} - set(TASK_ORDER))
    measured += [t for t in extra if get(t, into_label) and get(t, "mppi")]
    if not measured:
        return [(claim, UNMEASURED, "needs InTO and MPPI on the same task")]
    evs, ok, tie = [], True, False
    for t in measured:
        a, b = get(t, into_label), get(t, "mppi")
        outcome, _ = versus(a, b)
        ka, kb = a["num_samples"], b["num_samples"]
        fewer = ka is not None and kb is not None and ka <= kb
        ok &= outcome != "worse" and fewer
        tie |= outcome == "tie"
        c = bootstrap_comparison(a, b) if a.get("by_seed") and b.get("by_seed") else None
        evs.append(
            f"{t}: InTO {_cost_cell(a)} vs MPPI {_cost_cell(b)}, K {ka} vs {kb}"
            + {"better": "", "tie": " (a tie)", "worse": " (MPPI better)"}[outcome]
            + ("" if c is None else f"; InTO vs MPPI {_ci_text(c)}: {comparison_verdict(c)}")
        )
    verdict = _verdict(ok, measured, TASK_ORDER, tie)
    return [(claim, verdict, "; ".join(evs) + _coverage(measured, TASK_ORDER))]


def claims(stats: dict) -> list[tuple[str, str, str]]:
    """``[(claim, verdict, evidence)]`` for the paper's qualitative claims."""
    out = []

    def get(task, m):
        return stats.get((task, m))

    # 1. iLQG best on cartpole.
    claim = "iLQG is best on cartpole (lowest cost)"
    il = get("cartpole", "ilqg")
    others = [get("cartpole", m) for m in ("into", "into[paper]", "mppi", "naive")]
    others = [o for o in others if o is not None]
    if il is None or not others:
        out.append((claim, UNMEASURED, "needs cartpole with iLQG and another method"))
    else:
        outcomes = [versus(il, o) for o in others]
        ok = all(outcome != "worse" for outcome, _ in outcomes)
        tied = [
            (o, c) for o, (outcome, c) in zip(others, outcomes, strict=True) if outcome == "tie"
        ]
        ev = ", ".join(
            f"{s['label']}: {_cost_cell(s)} ({s['success_rate']:.0f} %)" for s in [il, *others]
        )
        if tied:
            ev += "; ties with " + ", ".join(f"{o['label']} ({_tie_text(c)})" for o, c in tied)
        verdict = FAILS if not ok else (TIES if tied else HOLDS)
        out.append((claim, verdict, ev))

    # 2. InTO beats MPPI on every task with fewer samples (for each InTO row present:
    # the default "into" and the paper's settings "into[paper]").
    into_labels = [m for m in ("into", "into[paper]") if any(lab == m for _, lab in stats)]
    for into_label in into_labels or ["into"]:
        out += _into_vs_mppi(get, stats, into_label)

    # 3. iLQG fails the three contact tasks; 4. naive fails push and obstacle avoidance.
    for method, wanted, claim in (
        ("ilqg", CONTACT_TASKS, "iLQG fails (0 %) the three contact tasks"),
        (
            "naive",
            ("push_object", "obstacle_avoidance"),
            "the naive combination fails push object and obstacle avoidance",
        ),
    ):
        measured = [t for t in wanted if get(t, method)]
        if not measured:
            out.append((claim, UNMEASURED, f"needs {method} on {', '.join(wanted)}"))
            continue
        ok = all(get(t, method)["successes"] == 0 for t in measured)
        ev = ", ".join(f"{t}: {get(t, method)['success_rate']:.0f} %" for t in measured)
        out.append((claim, _verdict(ok, measured, wanted), ev + _coverage(measured, wanted)))

    # 5. MPPI ~25 % on obstacle avoidance.
    claim = "MPPI succeeds only about 25 % on obstacle avoidance (we accept 10-40 %)"
    s = get("obstacle_avoidance", "mppi")
    if s is None:
        out.append((claim, UNMEASURED, "needs MPPI on obstacle_avoidance"))
    else:
        ok = 10.0 <= s["success_rate"] <= 40.0
        out.append(
            (
                claim,
                HOLDS if ok else FAILS,
                f"{s['success_rate']:.0f} % ({s['successes']}/{s['n']})",
            )
        )

    # 6. InTO 100 % on all four tasks.
    for into_label in into_labels or ["into"]:
        claim = f"InTO ({into_label}) reaches 100 % success on all four tasks"
        measured = [t for t in TASK_ORDER if get(t, into_label)]
        if not measured:
            out.append((claim, UNMEASURED, "needs InTO results"))
            continue
        ok = all(get(t, into_label)["success_rate"] == 100.0 for t in measured)
        ev = ", ".join(f"{t}: {get(t, into_label)['success_rate']:.0f} %" for t in measured)
        verdict = _verdict(ok, measured, TASK_ORDER)
        out.append((claim, verdict, ev + _coverage(measured, TASK_ORDER)))
    return out


def claims_markdown(stats: dict) -> str:
    rows = [[claim, f"**{verdict}**", ev] for claim, verdict, ev in claims(stats)]
    return _markdown_table(["Paper's claim", "In our data", "Evidence"], rows)


def _settings_line(stats: dict, manifest: dict | list[dict] | None) -> str:
    """One line of what the table holds; ``manifest`` may be one per results folder."""
    seeds = sorted({s["n"] for s in stats.values()})
    budgets = sorted({s["episode_steps"] for s in stats.values() if s["episode_steps"]})
    bits = [f"episodes per entry: {', '.join(map(str, seeds))}"]
    if budgets:
        bits.append(f"episode budget (steps): {', '.join(map(str, budgets))}")
    costs = sorted({str(s["costs"]) for s in stats.values() if s.get("costs")})
    if costs:
        bits.append(f"cost set: {', '.join(costs)}")
    manifests = [m for m in (manifest if isinstance(manifest, list) else [manifest]) if m]

    def each(key, cut=None):
        values = [str(m[key])[:cut] for m in manifests if m.get(key)]
        return ", ".join(dict.fromkeys(values))

    if manifests:
        bits.append(f"label: {', '.join(dict.fromkeys(str(m.get('label')) for m in manifests))}")
        if each("device_kind"):
            bits.append(f"device: {each('device_kind')}")
        if each("git_commit"):
            bits.append(f"commit: {each('git_commit', 10)}")
    return "; ".join(bits)


def _time_note(records: Sequence[dict]) -> str:
    """What the time column holds, where it is not only the programs' own wall times."""
    notes = []
    if any(r.get("own_planning_time_s") is not None for r in records):
        notes.append(
            " Where the run timed each method's own MPC step (`--step-timing-calls`): "
            "that step's median times the episode's steps."
        )
    if any(time_is_shared(r) for r in records):
        notes.append(
            ' "(shared)": the wall time of one program that several methods shared '
            "(`--batch-variants`), not the method's own (time each method's own step with "
            "`--step-timing-calls`)."
        )
    return "".join(notes)


def full_report(
    records: Iterable[dict],
    manifest: dict | list[dict] | None = None,
    reference: str = "into",
) -> str:
    """Markdown: our Table I, the paper's Table I, per-variant rows, the claims, and
    where the data has them, who decided the samplers' steps and ``reference``'s
    comparisons with every other row (95 % bootstrap intervals).

    ``manifest``: the run's manifest, or a list of them when the records come from
    several results folders.
    """
    records = list(records)
    stats = summarize(records)
    tasks = list(dict.fromkeys(t for t, _ in _order(stats)))
    parts = [
        "## Table I (ours)",
        _settings_line(stats, manifest),
        "Cost and time: mean over successful episodes (the paper's convention); "
        "N/A where none succeeded, with the mean over all episodes in parentheses. "
        "Time: planning wall time until completion (s)." + _time_note(records),
    ]
    if any("[" not in label for _, label in stats):
        parts.append(ours_table_i(stats))
    parts += [
        "## Table I of the paper (published figures, for reference; NOT our results)",
        paper_table_i(),
        "## Per method, ours beside the paper's figure",
        long_table(stats),
        "## The paper's qualitative claims in our data",
        claims_markdown(stats),
    ]
    decisions = decisions_markdown(stats)
    if decisions:
        parts += [
            "## Who decided the samplers' steps",
            "Medians over episodes of each episode's share of steps (or median): the "
            "kind of sample that carried the largest weight (the previous-plan or "
            "u_iLQG zero-noise candidate, a sample from q, a sample from C), how often "
            "the KL and proposal terms moved the pick off argmin S, and their share of "
            "the spread of the log-weights.",
            decisions,
        ]
    comparisons = comparisons_markdown(stats, reference)
    if comparisons and decisions:
        parts += [
            f"## {reference} against each other row (95 % bootstrap intervals)",
            "Success: difference in percentage points; cost: ratio of mean costs over "
            "all episodes (until completion or the budget); resampled over seeds, "
            "paired where both rows ran the same seeds.",
            comparisons,
        ]
    del tasks
    return "\n\n".join(parts)


# --------------------------------------------------------------------------------------
# Plots
# --------------------------------------------------------------------------------------
def plot(records: Iterable[dict], folder: str | Path) -> list[Path]:
    """Writes cost, success, planning-time and cost-curve PNGs; returns their paths."""
    import matplotlib  # lazily: plotting is optional

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    records = list(records)
    stats = summarize(records)
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    keys = _order(stats)
    tasks = list(dict.fromkeys(t for t, _ in keys))
    by_task = {t: [lab for tt, lab in keys if tt == t] for t in tasks}
    files = []

    def grid(title: str):
        fig, axes = plt.subplots(
            1, len(tasks), figsize=(max(4.0, 3.6 * len(tasks)), 3.6), squeeze=False
        )
        fig.suptitle(title)
        return fig, axes[0]

    def save(fig, name):
        fig.tight_layout()
        path = folder / name
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=100)
        plt.close(fig)
        store.atomic_write(path, buf.getvalue())  # never over a folder, device or FIFO
        files.append(path)

    def values(task, label, field):
        return [
            r[field]
            for r in records
            if r["task"] == task
            and r.get("label", r["method"]) == label
            and r.get(field) is not None
        ]

    # Cost per method: box plot with the episodes as points.
    fig, axes = grid("Total cost per episode (log scale)")
    for ax, task in zip(axes, tasks, strict=True):
        labels = by_task[task]
        data = [values(task, lab, "cost") for lab in labels]
        ax.boxplot([d or [math.nan] for d in data], showfliers=False)
        for i, d in enumerate(data, start=1):
            ok = [
                r.get("success")
                for r in records
                if r["task"] == task
                and r.get("label", r["method"]) == labels[i - 1]
                and r.get("cost") is not None
            ]
            colors = ["tab:green" if s else "tab:red" for s in ok]
            ax.scatter([i] * len(d), d, c=colors, s=12, zorder=3)
        ax.set_xticks(range(1, len(labels) + 1), labels, rotation=30, ha="right")
        if all(v > 0 for d in data for v in d) and any(data):
            ax.set_yscale("log")
        ax.set_title(_title(task))
        ax.set_ylabel("cost (green: success, red: failure)")
    save(fig, "cost.png")

    # Success rate.
    fig, axes = grid("Success rate")
    for ax, task in zip(axes, tasks, strict=True):
        labels = by_task[task]
        rates = [stats[(task, lab)]["success_rate"] for lab in labels]
        ax.bar(range(len(labels)), rates)
        for i, lab in enumerate(labels):
            s = stats[(task, lab)]
            ax.text(i, s["success_rate"] + 1, f"{s['successes']}/{s['n']}", ha="center", fontsize=8)
        ax.set_xticks(range(len(labels)), labels, rotation=30, ha="right")
        ax.set_ylim(0, 105)
        ax.set_ylabel("% success")
        ax.set_title(_title(task))
    save(fig, "success.png")

    # Planning time per episode (until completion) and median step time.
    fig, axes = grid("Planning time until completion per episode")
    for ax, task in zip(axes, tasks, strict=True):
        labels = by_task[task]
        data = [values(task, lab, "planning_time_s") for lab in labels]
        ax.boxplot([d or [math.nan] for d in data], showfliers=False)
        for i, d in enumerate(data, start=1):
            ax.scatter([i] * len(d), d, s=12, zorder=3, color="tab:blue")
        ax.set_xticks(range(1, len(labels) + 1), labels, rotation=30, ha="right")
        ax.set_ylabel("planning time (s)")
        ax.set_title(_title(task))
    save(fig, "planning_time.png")

    # Closed-loop cost over time for the first seed that has a curve.
    fig, axes = grid("Closed-loop running cost over time (first seed)")
    for ax, task in zip(axes, tasks, strict=True):
        drawn = False
        for lab in by_task[task]:
            recs = [
                r
                for r in records
                if r["task"] == task and r.get("label", r["method"]) == lab and r.get("cost_curve")
            ]
            if not recs:
                continue
            r = min(recs, key=lambda r: r["seed"])
            curve = r["cost_curve"]
            dt = r.get("dt") or 1.0
            ax.plot([dt * i for i in range(len(curve))], curve, label=f"{lab} (seed {r['seed']})")
            drawn = True
        if drawn:
            if all(v > 0 for line in ax.get_lines() for v in line.get_ydata()):
                ax.set_yscale("log")
            ax.legend(fontsize=7)
        ax.set_xlabel("time (s)")
        ax.set_ylabel("running cost")
        ax.set_title(_title(task))
    save(fig, "cost_curve.png")
    return files
