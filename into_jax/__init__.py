"""into_jax: iLQG + KL-control sampling (InTO) on MuJoCo MJX, in JAX.

Public API::

    import into_jax, tasks
    task = tasks.get("cartpole")
    controller = into_jax.make_controller("into", task)
    episode = jax.jit(
        lambda x0, key: into_jax.run_episode(task, controller, x0, key),
        compiler_options=into_jax.compiler_options(),  # on the CPU: compiles faster
    )
    result = episode(task.x0, jax.random.PRNGKey(0))

Names: ``into_jax.into``, ``mppi``, ``naive``, ``ps``, ``cem``, ``gradshoot`` and
``into_adaptive`` are the controller factories (functions: ``into_jax.into(task, ...)``
is a documented call); their modules stay importable (``from into_jax.into import
into``). The sampling machinery four of them share is the module ``into_jax.sampling``
(``sampler_controller``, ``SamplerInfo``, ``StepSamples``). Every other name is a
module, ``into_jax.ilqg`` included
(``ilqg.solve``, ``ilqg.make_params``; its factory is ``ilqg_controller``). One rule
for all would break documented calls; ``docs/DESIGN.md`` says which.
"""

from into_jax._mjx_import import import_mjx_quietly

import_mjx_quietly()  # before any module below imports mujoco.mjx

from into_jax import (
    adaptive,
    checks,
    compiler,
    derivatives,
    dynamics,
    ilqg,
    inspection,
    lqr,
    mixing,
    mpc,
    plotting,
    render,
    rollout,
    sampler,
    sampling,
    sharding,
    temperature,
    weights,
)
from into_jax.adaptive import into_adaptive
from into_jax.cache import enable_compilation_cache
from into_jax.cem import cem
from into_jax.compiler import compiler_options
from into_jax.controller import Controller, PlanState, Prediction, shift_plan
from into_jax.gradshoot import gradshoot
from into_jax.ilqg import ILQGResult
from into_jax.ilqg import ilqg as ilqg_controller
from into_jax.inspection import Reweighted, StepSamples, inspect_step, reweight
from into_jax.into import into
from into_jax.methods import hyperparameters, make_controller
from into_jax.methods import names as method_names
from into_jax.mpc import EpisodeResult, make_mpc_step, run_episode, run_episodes, seed_inputs
from into_jax.mppi import mppi
from into_jax.naive import naive
from into_jax.ps import ps
from into_jax.render import render_frames
from into_jax.rollout import Trajectory
from into_jax.sampling import SamplerInfo, sampler_controller
from into_jax.sharding import run_episodes_sharded
from into_jax.task import Task, make_task

__all__ = [
    "Controller",
    "EpisodeResult",
    "ILQGResult",
    "PlanState",
    "Prediction",
    "Reweighted",
    "SamplerInfo",
    "StepSamples",
    "Task",
    "Trajectory",
    "adaptive",
    "cem",
    "checks",
    "compiler",
    "compiler_options",
    "derivatives",
    "dynamics",
    "enable_compilation_cache",
    "gradshoot",
    "hyperparameters",
    "ilqg",
    "ilqg_controller",
    "inspect_step",
    "inspection",
    "into",
    "into_adaptive",
    "lqr",
    "make_controller",
    "make_mpc_step",
    "make_task",
    "method_names",
    "mixing",
    "mpc",
    "mppi",
    "naive",
    "plotting",
    "ps",
    "render",
    "render_frames",
    "reweight",
    "rollout",
    "run_episode",
    "run_episodes",
    "run_episodes_sharded",
    "sampler",
    "sampler_controller",
    "sampling",
    "seed_inputs",
    "sharding",
    "shift_plan",
    "temperature",
    "weights",
]
__version__ = "0.1.0"
