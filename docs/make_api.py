"""Writes ``docs/API.md``, the API reference, from the package's docstrings.

    python docs/make_api.py          # (re)write docs/API.md
    python docs/make_api.py --check  # exit 1 if docs/API.md is out of date

Only the standard library (``inspect``): every name of ``into_jax.__all__`` in sorted
order (functions: signature and docstring; classes: fields and docstring), then every
module ``into_jax.<module>`` (the first paragraph of the module docstring and the
signatures and docstrings of the functions and classes the module defines), then the
task registry ``into_jax.tasks``. Defaults are rendered without memory addresses, so
the output is deterministic.
"""

from __future__ import annotations

import argparse
import importlib
import inspect
import re
import sys
import types
import typing
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
API_MD = ROOT / "docs" / "API.md"
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

_ADDRESS = re.compile(r" at 0x[0-9a-fA-F]+")


class _Verbatim:
    """A default whose ``repr`` is the given text (for :func:`inspect.Signature`)."""

    def __init__(self, text: str) -> None:
        self.text = text

    def __repr__(self) -> str:
        return self.text


def _default(value: object) -> _Verbatim:
    if isinstance(value, (types.FunctionType, types.BuiltinFunctionType, type)):
        return _Verbatim(f"{value.__module__}.{value.__qualname__}")
    text = repr(value)
    if _ADDRESS.search(text):
        text = f"<{type(value).__module__}.{type(value).__qualname__}>"
    return _Verbatim(text)


def _annotation(hint: object) -> object:
    """A string annotation (``from __future__ import annotations``) without its quotes."""
    if isinstance(hint, typing.ForwardRef):
        hint = hint.__forward_arg__
    return _Verbatim(hint) if isinstance(hint, str) else hint


def signature(obj: object) -> str:
    """``(a, b=1, *, c=None) -> T`` with every default rendered stably."""
    try:
        sig = inspect.signature(obj)
    except (TypeError, ValueError):
        return "(...)"
    params = []
    for p in sig.parameters.values():
        if p.default is not p.empty:
            p = p.replace(default=_default(p.default))
        if p.annotation is not p.empty:
            p = p.replace(annotation=_annotation(p.annotation))
        params.append(p)
    ret = sig.return_annotation
    ret = ret if ret is sig.empty else _annotation(ret)
    return str(sig.replace(parameters=params, return_annotation=ret))


def _doc(obj: object) -> str:
    doc = inspect.getdoc(obj) or ""
    return f"```text\n{doc}\n```\n" if doc else "*(no docstring)*\n"


def _first_paragraph(module: types.ModuleType) -> str:
    doc = inspect.getdoc(module) or ""
    return doc.split("\n\n")[0].strip()


def _fields(cls: type) -> str:
    hints = getattr(cls, "__annotations__", {})
    defaults = getattr(cls, "_field_defaults", {})
    lines = []
    for name in cls._fields:
        line = f"- `{name}`"
        if name in hints:
            line += f": `{inspect.formatannotation(_annotation(hints[name]))}`"
        if name in defaults:
            line += f" = `{_default(defaults[name])!r}`"
        lines.append(line)
    return "\n".join(lines) + "\n"


def _entry(qualname: str, obj: object, level: str) -> str:
    if inspect.isclass(obj):
        out = f"{level} class `{qualname}`\n\n"
        if hasattr(obj, "_fields"):
            out += "Fields:\n\n" + _fields(obj) + "\n"
        else:
            out += f"`{qualname}{signature(obj)}`\n\n"
        return out + _doc(obj)
    return f"{level} `{qualname}{signature(obj)}`\n\n" + _doc(obj)


def _module_members(module: types.ModuleType) -> list[tuple[str, object]]:
    """The public functions and classes ``module`` defines (not re-exports), sorted."""
    members = []
    for name, obj in vars(module).items():
        if name.startswith("_") or not (inspect.isfunction(obj) or inspect.isclass(obj)):
            continue
        if getattr(obj, "__module__", None) == module.__name__:
            members.append((name, obj))
    return sorted(members)


def _module_section(label: str, module: types.ModuleType) -> str:
    out = f"## module `{label}`\n\n"
    para = _first_paragraph(module)
    if para:
        out += para + "\n\n"
    for name, obj in _module_members(module):
        out += _entry(f"{label}.{name}", obj, "###") + "\n"
    return out


def module_names() -> list[str]:
    """The package's public modules (``into_jax/<name>.py``, no leading underscore)."""
    return sorted(p.stem for p in (ROOT / "into_jax").glob("*.py") if not p.stem.startswith("_"))


def render() -> str:
    """The full text of ``docs/API.md``."""
    import into_jax

    tasks = importlib.import_module("into_jax.tasks")
    for module in (into_jax, tasks):  # not another checkout's install
        if ROOT not in Path(module.__file__).resolve().parents:
            raise SystemExit(
                f"{module.__name__} is imported from {module.__file__}, not from {ROOT}: "
                "run pip install -e . in this checkout"
            )
    names = sorted(into_jax.__all__)
    modules = module_names()
    out = [
        "# API reference\n\n",
        "Generated from the docstrings by `python docs/make_api.py` (do not edit by hand;\n"
        "`python docs/make_api.py --check` fails when this file is out of date).\n\n",
        "Names of `into_jax.__all__`, then the modules `into_jax.<module>`, then the task\n"
        "registry `into_jax.tasks`.\n\n",
        "## Contents\n\n",
    ]
    out += [f"- `into_jax.{n}`\n" for n in names]
    out += [f"- module `into_jax.{m}`\n" for m in modules]
    out.append("- module `into_jax.tasks`\n\n")
    functions = "".join(_entry(f"into_jax.{n}", getattr(into_jax, n), "###") + "\n" for n in names)
    out.append("## Functions and classes of `into_jax`\n\n" + functions + "\n")
    for m in modules:
        module = importlib.import_module(f"into_jax.{m}")
        out.append(_module_section(f"into_jax.{m}", module) + "\n")
    task_section = f"## module `into_jax.tasks`\n\n{_first_paragraph(tasks)}\n\n"
    for n in sorted(["default_config", "get", "names"]):
        task_section += _entry(f"into_jax.tasks.{n}", getattr(tasks, n), "###") + "\n"
    out.append(task_section)
    text = "".join(out)
    text = re.sub(r"\n{3,}", "\n\n", text).rstrip("\n") + "\n"
    return text


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--check", action="store_true", help="exit 1 if docs/API.md is stale")
    args = parser.parse_args(argv)
    text = render()
    if args.check:
        current = API_MD.read_text() if API_MD.exists() else ""
        if current != text:
            print(
                f"{API_MD.relative_to(ROOT)} is out of date: run python docs/make_api.py",
                file=sys.stderr,
            )
            return 1
        print(f"{API_MD.relative_to(ROOT)} is up to date")
        return 0
    API_MD.write_text(text)
    print(f"wrote {API_MD.relative_to(ROOT)} ({len(text.splitlines())} lines)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
