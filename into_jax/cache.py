"""JAX's persistent compilation cache, in one call (for scripts and notebooks).

MJX programs take minutes to compile on a CPU; with the cache on, a program that was
compiled before (same HLO, same jax/jaxlib, same device) is loaded from disk
instead. It changes no result.
"""

from __future__ import annotations

import os

DEFAULT_CACHE_DIR = "~/.cache/into_jax/jax"


def enable_compilation_cache(
    path: str | os.PathLike | None = None, min_compile_time_secs: float | None = None
) -> str:
    """Turns on JAX's persistent compilation cache and returns its folder.

    Args:
      path: the cache folder; default ``$INTO_JAX_CACHE_DIR``, else
        ``~/.cache/into_jax/jax`` (the folder the tests and ``into-bench`` use).
      min_compile_time_secs: only programs that took at least this long to compile
        are written (JAX's ``jax_persistent_cache_min_compile_time_secs``); ``None``
        leaves JAX's setting alone.
    """
    import jax

    if path is None:
        path = os.environ.get("INTO_JAX_CACHE_DIR") or DEFAULT_CACHE_DIR
    path = os.path.abspath(os.path.expanduser(os.fspath(path)))
    os.makedirs(path, exist_ok=True)
    if jax.config.jax_compilation_cache_dir != path:
        jax.config.update("jax_compilation_cache_dir", path)
    if min_compile_time_secs is not None:
        jax.config.update(
            "jax_persistent_cache_min_compile_time_secs", float(min_compile_time_secs)
        )
    return path
