"""How many passes over the horizon one control step runs, read off its program.

On a GPU a pass of ``T`` sequential steps costs about the same whatever the batch
width (docs/PERF.md), so a step's latency is set by the horizon-length loops it runs
one after another. The recommended InTO step runs two: iLQG's backward pass and one
batched rollout (the line search, the noisy samples and the samples from C under
iLQG's feedback policy together). A second rollout coming back fails here.
"""

import jax
import pytest
from jax.lax import Precision
from linear_models import point_mass_goal_task

import into_jax
from into_jax import tasks
from into_jax.sampling import sampler_controller
from into_jax_benchmarks.perf import horizon_scans

T = 7  # no other loop of the point mass's program has this length
GOAL = jax.numpy.array([0.5, -0.3, 0.0, 0.0])
BACKWARD = "while/while/scan"  # in iLQG's iteration and its regularisation loops
BATCH = "while/scan"  # the forward batch, in iLQG's iteration loop
SAMPLES = "scan"  # a rollout of the samples of its own
HIGHEST = Precision.HIGHEST


def _scans(task, controller):
    state = controller.init()
    return horizon_scans(
        controller.step, state, task.x0, jax.random.PRNGKey(0), horizon=task.horizon
    )


@pytest.fixture(scope="module")
def point_mass():
    return point_mass_goal_task(T, GOAL)


@pytest.mark.parametrize(
    "settings, want",
    [
        # The recommended InTO's switches: candidates and half the noise from C.
        (dict(candidates=True, proposal_share=0.5), [BACKWARD, BATCH]),
        (dict(candidates=False, proposal_share=0.5), [BACKWARD, BATCH]),
        (dict(candidates=True, proposal_share=0.0), [BACKWARD, BATCH]),
        # Open-loop samples around u_iLQG wait for the line search: one pass more.
        (
            dict(candidates=True, proposal_share=0.5, proposal_feedback=False),
            [BACKWARD, BATCH, SAMPLES],
        ),
        (dict(candidates=True, sample_around="ilqg"), [BACKWARD, BATCH, SAMPLES]),
        (dict(use_ilqg=False, k=0.0), [SAMPLES]),  # MPPI
    ],
)  # fmt: skip
def test_passes_over_the_horizon_per_step(point_mass, settings, want):
    settings = {"num_samples": 8, "lambda_": 1.0, "beta": 0.5, "k": 1.0, **settings}
    assert _scans(point_mass, sampler_controller(point_mass, **settings)) == want


def test_the_recommended_into_step_on_the_cartpole():
    task = tasks.get("cartpole")
    scans = _scans(task, into_jax.make_controller("into", task))
    assert scans == [BACKWARD, BATCH]


def _dot_precisions(fn, *args) -> list:
    """The ``precision`` of every ``dot_general`` in ``fn``'s program (nested ones too)."""

    def walk(jaxpr):
        for eqn in jaxpr.eqns:
            if eqn.primitive.name == "dot_general":
                yield eqn.params["precision"]
            for param in eqn.params.values():
                for sub in param if isinstance(param, (tuple, list)) else (param,):
                    sub = getattr(sub, "jaxpr", sub)
                    if hasattr(sub, "eqns"):
                        yield from walk(sub)

    return list(walk(jax.make_jaxpr(fn)(*args).jaxpr))


def test_every_matrix_product_asks_for_full_float32(point_mass, monkeypatch):
    """The physics, the costs, iLQG and the weights: no product is left to XLA's
    default, which is TF32 on recent NVIDIA GPUs (``into_jax.precision``)."""
    ctrl = sampler_controller(
        point_mass, num_samples=6, lambda_=1.0, beta=0.5, candidates=True, proposal_share=0.5
    )
    x0s, keys = into_jax.seed_inputs(point_mass, [0, 1])
    programs = [
        (lambda: ctrl.step(ctrl.init(), point_mass.x0, jax.random.PRNGKey(0)), ()),
        (lambda a, b: into_jax.run_episodes(point_mass, ctrl, a, b, 3).total_cost, (x0s, keys)),
    ]
    for fn, args in programs:
        found = _dot_precisions(fn, *args)
        assert len(found) > 20  # the products are there to check
        assert set(found) == {(HIGHEST, HIGHEST)}
    # The variable leaves XLA's choice: no precision asked for (a fresh task, since a
    # traced physics step is cached with the setting it was traced under).
    monkeypatch.setenv("INTO_JAX_MATMUL_PRECISION", "default")
    fresh = point_mass_goal_task(T, GOAL)
    ctrl = sampler_controller(fresh, num_samples=6, lambda_=1.0, beta=0.5, proposal_share=0.5)
    found = _dot_precisions(lambda: ctrl.step(ctrl.init(), fresh.x0, jax.random.PRNGKey(0)))
    left = [p for p in found if p is None]  # the few others ask for HIGHEST themselves
    assert len(left) > 20 and len(left) > 0.9 * len(found)
