"""Beyond the paper: ps, cem, gradshoot and into-adaptive.

* gradshoot's reverse-mode gradient against central finite differences (x64);
* each new method swings the cartpole up from hanging down, 3 seeds vmapped in one
  compiled program per method (test-only settings where the defaults do not: see
  ``CONFIGS`` and the README);
* each new method runs jitted MPC steps on a contact task (finger spinner);
* validation errors name the argument.
"""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from fast_compile import fast_jit

import into_jax
from into_jax import tasks
from into_jax.gradshoot import make_value_and_grad, reverse_mode_task
from into_jax.task import load_mjcf
from into_jax.tasks import cartpole

NEW_METHODS = ("into-adaptive", "ps", "cem", "gradshoot")
SEEDS = (0, 1, 2)
# Test-only settings (the defaults' results: docs/FIDELITY.md, "Defaults from rules"). Measured here
# (3 seeds, CPU): ps swings up in 389-400 steps, cem in 380-390 (std pinned at
# sqrt(0.04) = 0.2: min_std = max_std; with min_std 0.1 it took 666-1395 steps);
# gradshoot at its defaults (5 Adam steps of 0.05) swings up in 453-467 steps, but
# reverse mode through RK4 is the costliest program here, so the test runs 2 steps
# of 0.1 (382-387 steps); into-adaptive at the paper preset (K = 3, Sigma = 0.25 I around
# the previous plan) does not swing up, like into; around u_iLQG with Sigma = 0.01 I,
# the settings tests/test_closed_loop.py gives into, it does in 441-460 steps.
CONFIGS = {
    "ps": dict(num_samples=64, noise_sigma=0.04),
    "cem": dict(num_samples=64, num_elites=4, noise_sigma=0.04, min_std=0.2),
    "gradshoot": dict(steps=2, learning_rate=0.1),
    "into-adaptive": dict(sample_around="ilqg", noise_sigma=0.01),
}
# Episode budgets (control steps): a margin over the slowest seed measured.
BUDGETS = {"ps": 500, "cem": 500, "gradshoot": 600, "into-adaptive": 600}


def euler_cartpole(**overrides):
    """The cartpole task with MuJoCo's Euler integrator instead of RK4.

    gradshoot's tests use it: reverse mode through the RK4 step is the costliest
    program of the suite (3 seeds, 600 steps, measured on the shared 2-core CPU:
    520 s compile + 298 s run with RK4, 29 s + 10 s with Euler; both swing up,
    RK4 in 382-387 steps, Euler in 385-391)."""
    m = load_mjcf(cartpole.XML)
    m.opt.integrator = mujoco.mjtIntegrator.mjINT_EULER
    return cartpole.make(mj_model=m, **overrides)


def test_gradshoot_gradient_matches_finite_differences_x64():
    h = 1e-6
    with jax.enable_x64(True):
        task = euler_cartpole(horizon=5)
        vg = make_value_and_grad(task)
        x0 = jnp.asarray([0.1, 2.5, -0.3, 0.7], jnp.float64)
        U = jnp.asarray(np.random.default_rng(0).uniform(-0.8, 0.8, (5, 1)), jnp.float64)
        E = h * jnp.eye(5, dtype=jnp.float64).reshape(5, 5, 1)

        @fast_jit
        def both(U):  # one compiled program: reverse mode and the perturbed costs
            J_of = jax.vmap(lambda V: into_jax.rollout.rollout(task, x0, V).smooth_cost)
            return vg(x0, U)[1], (J_of(U + E) - J_of(U - E)) / (2 * h)

        g, fd = both(U)
        assert g.dtype == jnp.float64 and g.shape == (5, 1)
    np.testing.assert_allclose(np.asarray(g)[:, 0], np.asarray(fd), rtol=1e-6, atol=1e-6)
    assert float(jnp.max(jnp.abs(g))) > 1.0  # a non-trivial gradient


def test_reverse_mode_task_lowers_solver_iterations_only_where_needed():
    cp = tasks.get("cartpole", horizon=3)  # constraints disabled: unchanged
    assert reverse_mode_task(cp) is cp
    finger = tasks.get("finger_spinner", horizon=3)
    assert finger.mj_model.opt.iterations == 4
    plan = reverse_mode_task(finger)
    assert plan is not finger and plan.mj_model.opt.iterations == 1
    assert finger.mj_model.opt.iterations == 4  # the plant's model is untouched
    assert reverse_mode_task(finger, None) is finger


@pytest.fixture(scope="module")
def task():
    return tasks.get("cartpole")


@pytest.mark.slow
@pytest.mark.parametrize("method", NEW_METHODS)
def test_swing_up_within_budget(task, method):
    task = euler_cartpole() if method == "gradshoot" else task
    controller = into_jax.make_controller(method, task, **CONFIGS[method])
    x0s, keys = into_jax.seed_inputs(task, jnp.asarray(SEEDS))
    budget = BUDGETS[method]
    episodes = jax.jit(lambda x0s, keys: into_jax.run_episodes(task, controller, x0s, keys, budget))
    r = episodes(x0s, keys)
    print(method, "costs", np.asarray(r.total_cost), "steps", np.asarray(r.steps))
    assert bool(jnp.all(r.success)), (method, r.steps)
    assert int(jnp.sum(r.guard_steps)) == 0
    assert bool(jnp.all(jnp.isfinite(r.U))) and bool(jnp.all(jnp.abs(r.U) <= 1.0 + 1e-6))
    final = r.X[jnp.arange(3), r.steps]
    angle = np.arctan2(np.sin(final[:, 1]), np.cos(final[:, 1]))
    assert np.all(np.abs(angle) < 0.2)


@pytest.mark.slow
def test_new_methods_step_on_a_contact_task():
    """ps, cem, gradshoot: two jitted MPC steps on the finger spinner (small settings).

    into-adaptive is traced only (its iLQG compile on a contact task is the costly
    one, and the InTO machinery is compiled on every task by test_tasks)."""
    task = tasks.get("finger_spinner", horizon=4)
    small = {
        "ps": dict(num_samples=2),
        "cem": dict(num_samples=3, num_elites=2),
        "gradshoot": dict(steps=1),
        "into-adaptive": dict(num_samples=2),
    }
    for method in NEW_METHODS:
        ctrl = into_jax.make_controller(method, task, **small[method])
        state, x = ctrl.init(), task.x0
        if method == "into-adaptive":
            u, state, info = jax.eval_shape(ctrl.step, state, x, jax.random.PRNGKey(0))
            assert u.shape == (task.nu,) and info.k.shape == () and info.lambda_.shape == ()
            continue

        def mpc_step(state, x, key, ctrl=ctrl):
            u, state, info = ctrl.step(state, x, key)
            return u, state, info, task.step(x, u)

        step = fast_jit(mpc_step)
        for i in range(2):
            u, state, info, x = step(state, x, jax.random.PRNGKey(i))
            assert u.shape == (task.nu,) and state.U.shape == (4, task.nu)
            assert bool(jnp.all(jnp.isfinite(u))) and bool(jnp.all(jnp.isfinite(x)))
            assert bool(jnp.all(u >= task.u_lower)) and bool(jnp.all(u <= task.u_upper))
        assert not bool(into_jax.mpc.guard_fired(info)), method
        assert step._cache_size() == 1


@pytest.mark.parametrize(
    "method, kwargs, match",
    [
        ("into-adaptive", dict(ess_target=0.0), r"ess_target: must be in \(0, 1\]"),
        ("into-adaptive", dict(ess_target=1.5), r"ess_target: must be in \(0, 1\]"),
        ("into-adaptive", dict(k_min=2.0), r"k_min: must be in \[0, 1\]"),
        ("into-adaptive", dict(k_max=0.2, k_min=0.5), "k_min: must be <= k"),
        ("into-adaptive", dict(beta_max_factor=0.5), "beta_max_factor: must be >= 1"),
        ("into", dict(ess_target=-1.0), "ess_target"),
        ("mppi", dict(ess_target=2.0), "ess_target"),
        ("ps", dict(num_samples=0), "num_samples"),
        ("cem", dict(num_elites=65, num_samples=64), "num_elites: must be <= num_samples"),
        ("cem", dict(num_elites=0), "num_elites"),
        ("cem", dict(num_samples=1), "num_samples"),
        ("cem", dict(min_std=0.9), r"min_std: must be <= sqrt\(noise_sigma\)"),
        ("cem", dict(alpha=1.0), r"alpha: must be in \[0, 1\)"),
        ("cem", dict(noise_sigma=-0.1), "noise_sigma"),
        ("gradshoot", dict(learning_rate=0.0), "learning_rate"),
        ("gradshoot", dict(steps=0), "steps"),
        ("gradshoot", dict(grad_solver_iterations=0), "grad_solver_iterations"),
    ],
)
def test_bad_hyperparameters_are_named(method, kwargs, match):
    task = tasks.get("cartpole", horizon=4)
    with pytest.raises(ValueError, match=match):
        into_jax.make_controller(method, task, **kwargs)


def test_bad_types_are_named():
    task = tasks.get("cartpole", horizon=4)
    with pytest.raises(TypeError, match="optimizer"):
        into_jax.make_controller("gradshoot", task, optimizer="adam")
    with pytest.raises(TypeError, match="ess_target"):
        into_jax.make_controller("into-adaptive", task, ess_target="half")


def test_reverse_mode_task_steps_its_own_one_iteration_model():
    """The copy ``gradshoot`` plans on must step its own model (1 solver iteration), not
    the original's: only that one is reverse-differentiable through MJX's solver loop.
    Traced only (``eval_shape``), nothing compiles."""
    from into_jax.gradshoot import reverse_mode_task

    task = tasks.get("finger_spinner", horizon=4)
    copy = reverse_mode_task(task, 1)
    assert copy is not task and int(copy.mj_model.opt.iterations) == 1
    x, u = task.x0, jnp.zeros(task.nu)
    grad = jax.eval_shape(jax.grad(lambda u: jnp.sum(copy.step(x, u))), u)
    assert grad.shape == (task.nu,)
    with pytest.raises(ValueError, match="Reverse-mode"):  # the original solver loop
        jax.eval_shape(jax.grad(lambda u: jnp.sum(task.step(x, u))), u)
