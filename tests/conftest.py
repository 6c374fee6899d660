"""Shared test settings.

The persistent compilation cache lets repeated runs (and CI on a warm machine) skip
XLA compiles; it changes no result.
"""

import os

import jax

jax.config.update(
    "jax_compilation_cache_dir",
    os.environ.get("INTO_JAX_CACHE_DIR", os.path.expanduser("~/.cache/into_jax/jax")),
)
jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)
