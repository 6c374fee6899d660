"""Benchmarks of the paper's evaluation (Table I): the ``into-bench`` command.

* :mod:`benchmarks.cli` -- ``into-bench quick | run | table | plot | video | ablate``;
  its pieces: :mod:`benchmarks.spec` (labels, ``--set``, the run spec and its
  fingerprint), :mod:`benchmarks.store` (the results folder: lock, parts, manifest,
  resume) and :mod:`benchmarks.runner` (controllers, compiled programs, the pairs);
* :mod:`benchmarks.report` -- the markdown tables (ours beside the paper's Table I),
  the paper's qualitative claims checked against our data, and the plots;
* :mod:`benchmarks.video` -- renders one closed-loop episode to MP4.

Results are JSON Lines, one object per episode (see :mod:`benchmarks.cli`).
"""
