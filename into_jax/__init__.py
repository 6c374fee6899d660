"""into_jax: iLQG + KL-control sampling (InTO) on MuJoCo MJX, in JAX.

Public API::

    import jax

    import into_jax
    from into_jax import tasks

    task = tasks.get("cartpole")
    controller = into_jax.make_controller("into", task)
    episode = jax.jit(
        lambda x0, key: into_jax.run_episode(task, controller, x0, key),
        compiler_options=into_jax.compiler_options(),  # on the CPU: compiles faster
    )
    result = episode(task.x0, jax.random.PRNGKey(0))

Names: the package exports functions and types (``__all__``), and every module is
``into_jax.<module>``: no package-level name hides a module. A method is built by its
registry name (``make_controller("ilqg", task)``), or with its factory imported from
its module (``from into_jax.into import into``). ``docs/DESIGN.md``, "Names at the
package level".
"""

from into_jax import _mjx_import

_mjx_import.import_mjx_quietly()  # before any module below imports mujoco.mjx

# Every module, so that ``into_jax.<module>`` is bound after ``import into_jax``.
from into_jax import (  # noqa: F401
    adaptive,
    cache,
    cem,
    checks,
    compiler,
    controller,
    derivatives,
    dynamics,
    gradshoot,
    ilqg,
    inspection,
    into,
    lqr,
    methods,
    mixing,
    mpc,
    mppi,
    naive,
    plotting,
    precision,
    problem,
    ps,
    render,
    rollout,
    rules,
    sampler,
    sampling,
    sharding,
    small_linalg,
    splines,
    task,
    temperature,
    weights,
)
from into_jax.cache import enable_compilation_cache
from into_jax.compiler import compiler_options
from into_jax.controller import Controller, PlanState, Prediction, shift_plan
from into_jax.ilqg import ILQGResult
from into_jax.inspection import Reweighted, inspect_step, reweight
from into_jax.methods import explain_hyperparameters, hyperparameters, make_controller
from into_jax.methods import names as method_names
from into_jax.mpc import (
    EpisodeCarry,
    EpisodeResult,
    advance_episode,
    advance_episodes,
    finish_episode,
    make_mpc_step,
    run_episode,
    run_episodes,
    seed_inputs,
    start_episode,
    start_episodes,
)
from into_jax.problem import Problem
from into_jax.render import render_frames
from into_jax.rollout import Trajectory
from into_jax.sampling import SamplerInfo, StepSamples
from into_jax.sharding import advance_episodes_sharded, run_episodes_sharded
from into_jax.task import Task, make_task

__all__ = [
    "Controller",
    "EpisodeCarry",
    "EpisodeResult",
    "ILQGResult",
    "PlanState",
    "Prediction",
    "Problem",
    "Reweighted",
    "SamplerInfo",
    "StepSamples",
    "Task",
    "Trajectory",
    "advance_episode",
    "advance_episodes",
    "advance_episodes_sharded",
    "compiler_options",
    "enable_compilation_cache",
    "explain_hyperparameters",
    "finish_episode",
    "hyperparameters",
    "inspect_step",
    "make_controller",
    "make_mpc_step",
    "make_task",
    "method_names",
    "render_frames",
    "reweight",
    "run_episode",
    "run_episodes",
    "run_episodes_sharded",
    "seed_inputs",
    "shift_plan",
    "start_episode",
    "start_episodes",
]
__version__ = "0.1.0"
