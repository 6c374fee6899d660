"""Imports ``mujoco.mjx`` once, without its two optional-backend messages.

MJX's ``mujoco/mjx/warp/__init__.py`` prints ``Failed to import warp: ...`` and
``Failed to import mujoco_warp: ...`` on stdout when the optional ``warp-lang``
package is absent (this library uses MJX's jax backend only). Those two lines are
dropped; anything else the import prints passes through, and an import error is
raised as usual.
"""

from __future__ import annotations

import contextlib
import io
import sys

_OPTIONAL_BACKEND = ("Failed to import warp:", "Failed to import mujoco_warp:")


def without_backend_messages(text: str) -> str:
    """``text`` less the lines that report the optional warp backend missing."""
    lines = text.splitlines(keepends=True)
    return "".join(line for line in lines if not line.startswith(_OPTIONAL_BACKEND))


def import_mjx_quietly() -> None:
    if "mujoco.mjx" in sys.modules:
        return
    buffer = io.StringIO()
    try:
        with contextlib.redirect_stdout(buffer):
            import mujoco.mjx  # noqa: F401
    finally:
        sys.stdout.write(without_backend_messages(buffer.getvalue()))
