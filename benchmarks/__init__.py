"""Benchmarks of the paper's evaluation (Table I): the ``into-bench`` command.

* :mod:`into_jax_benchmarks.cli` -- ``into-bench quick | run | table | plot | video | ablate``;
  its pieces: :mod:`into_jax_benchmarks.spec` (labels, ``--set``, the run spec and its
  fingerprint), :mod:`into_jax_benchmarks.store` (the results folder: lock, parts, manifest,
  resume) and :mod:`into_jax_benchmarks.runner` (controllers, compiled programs, the pairs);
* :mod:`into_jax_benchmarks.report` -- the markdown tables (ours beside the paper's Table I),
  the paper's qualitative claims checked against our data, and the plots;
* :mod:`into_jax_benchmarks.video` -- renders one closed-loop episode to MP4.

Results are JSON Lines, one object per episode (see :mod:`into_jax_benchmarks.cli`).
The repository's ``benchmarks/`` folder is installed as ``into_jax_benchmarks``
(``pyproject.toml``), and that is its only name.
"""

if __name__ != "into_jax_benchmarks":  # imported as the top-level ``benchmarks``
    raise ImportError(
        f"{__name__}: the benchmarks are the package into_jax_benchmarks; run them as "
        "`python -m into_jax_benchmarks.NAME` or `into-bench`"
    )
