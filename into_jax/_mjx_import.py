"""Imports ``mujoco.mjx`` once, without its two optional-backend messages.

MJX's ``mujoco/mjx/warp/__init__.py`` (mujoco-mjx 3.17) tries ``import warp`` and
MJX's bundled ``mujoco_warp`` and, where they fail, calls the builtin ``print``:
``Failed to import warp: ...`` and ``Failed to import mujoco_warp: ...`` on stdout (not
``warnings`` or ``logging``, and no setting turns it off). This library uses MJX's jax
backend only, so those two messages say nothing to its users.

Only that module is silenced, and only those two messages: while it executes, its
globals hold a ``print`` that drops them and passes anything else to the builtin. The
process's ``sys.stdout`` and ``builtins.print`` are never replaced, so output from other
modules or threads during the import is untouched; afterwards the module is as MJX
made it (its loader, no ``print`` of ours). An import error is raised as usual.
"""

from __future__ import annotations

import builtins
import importlib.abc
import importlib.machinery
import sys
from typing import Any

_WARP_MODULE = "mujoco.mjx.warp"
_OPTIONAL_BACKEND = ("Failed to import warp:", "Failed to import mujoco_warp:")


def is_backend_message(*args: Any) -> bool:
    """Whether ``print(*args)`` is one of MJX's two optional-backend messages."""
    return bool(args) and isinstance(args[0], str) and args[0].startswith(_OPTIONAL_BACKEND)


def print_unless_backend_message(*args: Any, **kwargs: Any) -> None:
    """``print``, less MJX's two optional-backend messages."""
    if not is_backend_message(*args):
        builtins.print(*args, **kwargs)


class _QuietLoader(importlib.abc.Loader):
    """Runs the real loader of ``mujoco.mjx.warp`` with our ``print`` in its globals."""

    def __init__(self, loader: importlib.abc.Loader) -> None:
        self.loader = loader

    def create_module(self, spec):
        return self.loader.create_module(spec)

    def exec_module(self, module) -> None:
        module.__dict__["print"] = print_unless_backend_message
        try:
            self.loader.exec_module(module)
        finally:
            module.__dict__.pop("print", None)
            module.__loader__ = self.loader
            if module.__spec__ is not None:
                module.__spec__.loader = self.loader


class _QuietFinder(importlib.abc.MetaPathFinder):
    """Finds ``mujoco.mjx.warp`` as the path finder does, with :class:`_QuietLoader`."""

    def find_spec(self, fullname, path=None, target=None):
        if fullname != _WARP_MODULE:
            return None
        spec = importlib.machinery.PathFinder.find_spec(fullname, path)
        if spec is not None and spec.loader is not None:
            spec.loader = _QuietLoader(spec.loader)
        return spec


def import_mjx_quietly() -> None:
    """Imports ``mujoco.mjx`` (once) without the two messages; a no-op once imported."""
    if "mujoco.mjx" in sys.modules:
        return
    finder = _QuietFinder()
    sys.meta_path.insert(0, finder)
    try:
        import mujoco.mjx  # noqa: F401
    finally:
        sys.meta_path.remove(finder)
