"""Matrix products at full float32 precision in into_jax's programs.

On NVIDIA GPUs from Ampere on (A100, H100, H200), XLA computes a float32 matrix
product in TF32 by default: operands rounded to a 10-bit mantissa, about ``1e-3``
relative. MJX's physics, the costs (``x' Q x`` at ``Q ~ 1e5``), iLQG's backward pass
and the weights' quadratic forms then lose what float32 holds, and the result of a
product depends on which kernel the batch width selects, so the same physics step in
two programs (a rollout of ``K`` samples, the plant) no longer agrees to rounding
(``ilqg.nominal_trajectory``'s test of the predicted state fails, and iLQG rolls its
nominal out again). :func:`precise` traces a function under
``jax.default_matmul_precision``: every product without an explicit precision inside
it asks for ``"highest"``, full float32, on every backend (the CPU computes float32
products in full anyway). The library sets nothing globally; a function wrapped here
carries the setting into any ``jit``, ``vmap`` or ``scan`` that traces it.

``INTO_JAX_MATMUL_PRECISION`` (read when a function is first traced: a jitted
function keeps the setting of its first trace) overrides the
setting: ``"default"`` leaves XLA's own choice (TF32 on those GPUs), or any value
``jax.default_matmul_precision`` takes (``"float32"``, ``"tensorfloat32"``,
``"bfloat16"``, ...).
"""

from __future__ import annotations

import functools
import os
from collections.abc import Callable
from typing import Any

import jax

ENV = "INTO_JAX_MATMUL_PRECISION"
DEFAULT = "highest"


def matmul_precision() -> str | None:
    """The precision :func:`precise` traces under: ``INTO_JAX_MATMUL_PRECISION`` or
    ``"highest"``; ``None`` for ``"default"`` (XLA's own)."""
    value = os.environ.get(ENV, DEFAULT).strip() or DEFAULT
    return None if value == "default" else value


def precise(fn: Callable[..., Any]) -> Callable[..., Any]:
    """``fn`` traced with float32 matrix products at :func:`matmul_precision`.

    Examples:
      >>> import jax, jax.numpy as jnp
      >>> from into_jax.precision import precise
      >>> f = precise(lambda a, b: a @ b)
      >>> "precision=(Precision.HIGHEST, Precision.HIGHEST)" in str(
      ...     jax.make_jaxpr(f)(jnp.ones((2, 2)), jnp.ones((2, 2))))
      True
    """

    @functools.wraps(fn)
    def wrapped(*args: Any, **kwargs: Any) -> Any:
        precision = matmul_precision()
        if precision is None:
            return fn(*args, **kwargs)
        with jax.default_matmul_precision(precision):
            return fn(*args, **kwargs)

    return wrapped
