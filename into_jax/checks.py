"""Argument checks shared by the controller factories (a leaf: imports nothing of the package).

Each check returns the value as the type it was checked as, and raises ``TypeError``
(wrong kind of value) or ``ValueError`` (out of range) whose message starts with the
argument's name and states the allowed range. A traced value (a hyperparameter
passed into ``jit``/``vmap``) passes unchecked where the check says so: its range is
checked where the same setting is built outside ``jit``.

A number is checked, never parsed: ``int``, ``float``, a NumPy integer or floating
scalar, or a 0-d numeric array (NumPy or a concrete JAX array) passes
(:func:`check_number`); a string (``"0.1"``), a ``bool`` and anything else is a
``TypeError``.
"""

from __future__ import annotations

from typing import Any

import jax
import numpy as np


def is_traced(value: Any) -> bool:
    """Whether ``value`` is a JAX tracer (a hyperparameter passed as a traced input).

    Traced hyperparameters cannot be range-checked in Python; their checks run where
    the value is concrete (the same settings built outside ``jit``).
    """
    return isinstance(value, jax.core.Tracer)


def check_number(name: str, value: Any, expected: str = "a number") -> float:
    """A real number as a float (not a string, not a bool); a traced value passes as is.

    Args:
      name: the argument's name, first in the message.
      value: ``int``, ``float``, a NumPy integer/floating scalar or a 0-d array of an
        integer or floating dtype.
      expected: what the message says was expected (e.g. ``"a positive number"``).

    Raises:
      TypeError: ``value`` is of another kind (a string is never converted).

    Examples:
      >>> import numpy as np
      >>> from into_jax.checks import check_number
      >>> check_number("k", np.float32(0.5)), check_number("k", 2)
      (0.5, 2.0)
      >>> check_number("lambda_", "0.1")
      Traceback (most recent call last):
      ...
      TypeError: lambda_: expected a number, got the string '0.1' (strings are not converted)
      >>> check_number("lambda_", True)
      Traceback (most recent call last):
      ...
      TypeError: lambda_: expected a number, got True (a bool)
    """
    if is_traced(value):
        return value
    if isinstance(value, (str, bytes)):
        raise TypeError(
            f"{name}: expected {expected}, got the string {value!r} (strings are not converted)"
        )
    if isinstance(value, (bool, np.bool_)):
        raise TypeError(f"{name}: expected {expected}, got {value!r} (a bool)")
    if isinstance(value, (int, float, np.integer, np.floating)):
        return float(value)
    dtype, ndim = getattr(value, "dtype", None), getattr(value, "ndim", None)
    if ndim == 0 and dtype is not None and np.dtype(dtype).kind in "iuf":
        return float(value)
    raise TypeError(f"{name}: expected {expected}, got {value!r:.80}")


def check_numbers(name: str, value: Any, expected: str = "numbers") -> np.ndarray:
    """An array of real numbers as float64 (any shape; the caller checks it): ints and
    floats only, where NumPy would also convert strings (``["0.1"]``), bools and
    objects.

    Raises:
      TypeError: ``value`` is traced, does not convert, or holds something else.

    Examples:
      >>> from into_jax.checks import check_numbers
      >>> check_numbers("x0", [1, 2.5])
      array([1. , 2.5])
      >>> check_numbers("x0", ["0", "1"], "[2] numbers")
      Traceback (most recent call last):
      ...
      TypeError: x0: expected [2] numbers, got ['0', '1'] (dtype <U1)
    """
    if is_traced(value):
        raise TypeError(f"{name}: expected {expected}, got a traced array (a concrete one here)")
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError) as err:
        raise TypeError(f"{name}: expected {expected}, got {value!r:.120}") from err
    if arr.dtype.kind not in "iuf":
        raise TypeError(f"{name}: expected {expected}, got {value!r:.120} (dtype {arr.dtype})")
    return arr.astype(np.float64)


def check_positive(name: str, value: Any) -> float:
    """A finite number > 0, as a float; a traced value (inside ``jit``) passes as is.

    Examples:
      >>> from into_jax.checks import check_positive
      >>> check_positive("lambda_", 2)
      2.0
      >>> check_positive("lambda_", 0)
      Traceback (most recent call last):
      ...
      ValueError: lambda_: must be a finite number > 0, got 0
      >>> check_positive("lambda_", "big")
      Traceback (most recent call last):
      ...
      TypeError: lambda_: expected a positive number, got the string 'big' (strings are not...
    """
    if is_traced(value):
        return value
    v = check_number(name, value, "a positive number")
    if not v > 0 or v != v or v == float("inf"):
        raise ValueError(f"{name}: must be a finite number > 0, got {value!r}")
    return v


def check_int(name: str, value: Any, minimum: int = 1) -> int:
    """An integer ``>= minimum`` (a NumPy integer is accepted; ``bool`` is not).

    Examples:
      >>> import numpy as np
      >>> from into_jax.checks import check_int
      >>> check_int("num_samples", np.int64(8))
      8
      >>> check_int("num_samples", 2.5)
      Traceback (most recent call last):
      ...
      TypeError: num_samples: expected an integer >= 1, got 2.5
      >>> check_int("horizon", 1, minimum=2)
      Traceback (most recent call last):
      ...
      ValueError: horizon: must be an integer >= 2, got 1
    """
    if isinstance(value, bool) or not isinstance(value, int):
        if isinstance(value, np.integer):
            value = int(value)
        else:
            raise TypeError(f"{name}: expected an integer >= {minimum}, got {value!r}")
    if value < minimum:
        raise ValueError(f"{name}: must be an integer >= {minimum}, got {value}")
    return value


def check_choice(name: str, value: Any, choices: tuple[str, ...]) -> str:
    """One of ``choices``."""
    if value not in choices:
        raise ValueError(f"{name}: must be one of {choices}, got {value!r}")
    return value


def check_unit(name: str, value: Any) -> float:
    """A number in ``[0, 1]``, as a float; a traced value (inside ``jit``) passes as is.

    Examples:
      >>> from into_jax.checks import check_unit
      >>> check_unit("k", 1)
      1.0
      >>> check_unit("k", 1.5)
      Traceback (most recent call last):
      ...
      ValueError: k: must be in [0, 1], got 1.5
    """
    if is_traced(value):
        return value
    v = check_number(name, value, "a number in [0, 1]")
    if not 0.0 <= v <= 1.0:
        raise ValueError(f"{name}: must be in [0, 1], got {value!r}")
    return v


def check_ess_target(value: Any) -> float:
    """``ess_target`` must be a number in ``(0, 1]``; raises ``TypeError``/``ValueError``.

    A traced value (a swept hyperparameter inside ``jit``) passes unchecked.
    """
    if is_traced(value):
        return value
    v = check_number("ess_target", value, "a number in (0, 1]")
    if not 0.0 < v <= 1.0:
        raise ValueError(f"ess_target: must be in (0, 1] (a fraction of K), got {value!r}")
    return v


def check_beta_max_factor(value: Any) -> float:
    """``beta_max_factor``: a finite number ``>= 1``."""
    v = check_positive("beta_max_factor", value)
    if v < 1.0:
        raise ValueError(f"beta_max_factor: must be >= 1, got {value!r}")
    return v
