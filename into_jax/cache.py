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

    Raises:
      ValueError: the folder is not one and cannot be made one (e.g. the path names a
        regular file, or lies under one); the message names where the path came from
        (``path`` or ``INTO_JAX_CACHE_DIR``), and JAX's settings are left alone.
    """
    import jax

    source = "path"
    if path is None:
        from_env = os.environ.get("INTO_JAX_CACHE_DIR")
        source = "INTO_JAX_CACHE_DIR" if from_env else "the default cache folder"
        path = from_env or DEFAULT_CACHE_DIR
    path = os.path.abspath(os.path.expanduser(os.fspath(path)))
    try:
        os.makedirs(path, exist_ok=True)
    except OSError as err:  # FileExistsError for a file, NotADirectoryError under one
        kind = "is a file, not a folder" if os.path.isfile(path) else "cannot be created"
        raise ValueError(
            f"{source}: {path} {kind} ({err.strerror or err}); give a folder for JAX's "
            "compilation cache"
        ) from err
    if jax.config.jax_compilation_cache_dir != path:
        jax.config.update("jax_compilation_cache_dir", path)
    if min_compile_time_secs is not None:
        jax.config.update(
            "jax_persistent_cache_min_compile_time_secs", float(min_compile_time_secs)
        )
    return path
