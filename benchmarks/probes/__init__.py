"""One-off measurements behind ``docs/PERF.md`` and ``docs/FIDELITY.md``.

Each module is run as ``python -m into_jax_benchmarks.probes.NAME --help``; ``README.md`` beside
this file lists what each one measured and where its finding is recorded. None of them
is part of ``into-bench``.
"""
