"""What the GPU did in :mod:`jax.profiler` traces: span, busy time, events, top kernels.

Reads every ``*.trace.json.gz`` under the folders given (the traces ``seed_batching
--profile`` writes; ``gpu_run.sh steps`` brings them back in parts) and prints, per
trace, the span of its GPU events, the time some GPU event was running (their union),
how many events ran and how many were copies, and the kernels that took the most time.
One control step of the finger's InTO program is some 40,000 GPU events, most of them
far shorter than their launch: the step is latency-bound, and its time follows the
number of events run one after another (docs/PERF.md, "The InTO step at its floor").

    cat traces.tgz.part-* | tar xzf - -C /tmp
    python -m into_jax_benchmarks.probes.trace_summary /tmp/traces --out summary.json
"""

from __future__ import annotations

import argparse
import collections
import gzip
import json
from pathlib import Path


def summarise(path: Path, top: int = 8) -> dict:
    """The GPU events of one Chrome-format trace, summarised."""
    events = json.load(gzip.open(path))["traceEvents"]
    names = {
        e["pid"]: e["args"]["name"]
        for e in events
        if e.get("ph") == "M" and e.get("name") == "process_name"
    }
    gpu = {pid for pid, name in names.items() if "/device:GPU" in name}
    xs = [e for e in events if e.get("ph") == "X" and e["pid"] in gpu]
    if not xs:
        return {"trace": str(path), "gpu_events": 0}
    spans = sorted((e["ts"], e["ts"] + e["dur"]) for e in xs)
    busy, (lo, hi) = 0.0, spans[0]
    for start, end in spans[1:]:
        if start > hi:
            busy, lo, hi = busy + hi - lo, start, end
        else:
            hi = max(hi, end)
    busy += hi - lo
    total, count = collections.Counter(), collections.Counter()
    for e in xs:
        key = e["name"].split("(")[0][:60]
        total[key] += e["dur"]
        count[key] += 1
    copies = sum(n for k, n in count.items() if "memcpy" in k.lower())
    t0, t1 = spans[0][0], max(end for _, end in spans)
    return {
        "trace": str(path),
        "span_ms": (t1 - t0) / 1e3,
        "busy_ms": busy / 1e3,
        "gpu_events": len(xs),
        "copy_events": copies,
        "top": [{"name": k, "ms": v / 1e3, "count": count[k]} for k, v in total.most_common(top)],
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m into_jax_benchmarks.probes.trace_summary", description=__doc__
    )
    p.add_argument("folders", nargs="+")
    p.add_argument("--out", default=None)
    args = p.parse_args(argv)
    rows = []
    for folder in args.folders:
        for path in sorted(Path(folder).rglob("*.trace.json.gz")):
            row = summarise(path)
            row["trace"] = str(path.relative_to(folder))
            rows.append(row)
            print(
                f"{row['trace'][:60]:60s} span {row.get('span_ms', 0):8.1f} ms  busy "
                f"{row.get('busy_ms', 0):7.1f} ms  events {row['gpu_events']:7d}  "
                f"copies {row.get('copy_events', 0):6d}"
            )
    if args.out:
        Path(args.out).write_text(json.dumps(rows, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
