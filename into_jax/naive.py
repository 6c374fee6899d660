"""The naive combination of the paper's Section V.

iLQG's output is MPPI's sampling mean, and MPPI's output (shifted) warm-starts
iLQG at the next step. The weights are plain MPPI weights (``k = 0``) around that
mean: the samples never learn how confident iLQG is.
"""

from __future__ import annotations

from typing import Any

from into_jax.controller import Controller
from into_jax.ilqg import ILQGParams
from into_jax.sampling import sampler_controller
from into_jax.task import Task


def naive(
    task: Task,
    *,
    num_samples: int,
    lambda_: float,
    noise_sigma: Any = 0.25,
    candidates: bool = False,
    ilqg: ILQGParams | None = None,
) -> Controller:
    """The naive combination controller.

    Args:
      task: the task.
      num_samples: MPPI samples per step ``K >= 1``.
      lambda_: MPPI temperature ``> 0``.
      noise_sigma: sampling covariance.
      candidates: beyond the paper: the first two samples are the shifted previous
        plan and ``u_iLQG`` (zero noise); see :func:`into_jax.sampling.sampler_controller`.
      ilqg: iLQG's settings, ``ILQGParams`` (``None``: the defaults); see
        :func:`into_jax.sampling.ilqg_config` (the registry takes flat keys).
    """
    return sampler_controller(
        task,
        num_samples=num_samples,
        lambda_=lambda_,
        noise_sigma=noise_sigma,
        use_ilqg=True,
        k=0.0,
        sample_around="ilqg",
        candidates=candidates,
        ilqg=ilqg,
    )
