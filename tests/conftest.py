"""Shared test settings.

The persistent compilation cache lets repeated runs (and CI on a warm machine) skip
XLA compiles; it changes no result.
"""

import os

import jax
import pytest

jax.config.update(
    "jax_compilation_cache_dir",
    os.environ.get("INTO_JAX_CACHE_DIR", os.path.expanduser("~/.cache/into_jax/jax")),
)
jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)


@pytest.fixture(autouse=True)
def _fresh_trace_caches_around_x64(request):
    """x64 tests toggle ``jax.enable_x64``; JAX's in-memory trace caches of inner
    jitted functions (e.g. ``jnp.tril`` inside MJX's RK4) can then hand a float32
    trace to a float64 one ("operand type mismatch" at lowering). Clearing them
    around those tests avoids it; the persistent compilation cache is untouched."""
    x64 = "x64" in request.node.name
    if x64:
        jax.clear_caches()
    yield
    if x64:
        jax.clear_caches()


@pytest.fixture(scope="module")
def cli_cache_dir(tmp_path_factory):
    """The CLI's compilation cache in a temporary folder for one test module, unless the
    caller set ``INTO_JAX_CACHE_DIR`` (then that one is kept)."""
    if not os.environ.get("INTO_JAX_CACHE_DIR"):
        os.environ["INTO_JAX_CACHE_DIR"] = str(tmp_path_factory.mktemp("jax_cache"))
        yield
        del os.environ["INTO_JAX_CACHE_DIR"]
    else:
        yield
