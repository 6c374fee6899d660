"""Defaults from rules (``into_jax.rules``): at a fixed task the derived settings are the
module docstring's formulas; ``hyperparameters`` puts them where ``methods`` says and
``explain_hyperparameters`` names each value's source; the paper's four methods keep
their rows on the paper's tasks; and multiplying every cost by 1000 leaves the samplers'
decisions unchanged (a pendulum at a short horizon, XLA's optimisation off:
``tests/fast_compile.py``).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from fast_compile import fast_jit

import into_jax
from into_jax import methods, rules, tasks
from into_jax.rules import RULES, Rules, control_curvature, explain_rules, rule_settings

PAPER_TASKS = ["cartpole", "finger_spinner", "push_object", "obstacle_avoidance"]
BEYOND = ["into-adaptive", "ps", "cem", "gradshoot"]
ILQG_RULE = {"iterations", "cold_iterations", "mu_init", "mu_min", "mu_max"}
SCALE = 1000.0


@pytest.fixture(scope="module")
def pendulum():
    return tasks.get("pendulum")


@pytest.fixture(scope="module")
def push_t():
    return tasks.get("push_t")


# -- the formulas at a fixed task ------------------------------------------------------------
def test_the_pendulum_s_derived_settings_are_the_docstring_s(pendulum):
    # ctrlrange -1 1 (half range 1); l = 50 (1 - cos theta) + u^2, so h = d^2 l/du^2 = 2.
    assert control_curvature(pendulum) == 2.0
    s2 = (RULES.noise_fraction * 1.0) ** 2  # 0.25
    ilqg = dict(
        iterations=1,
        cold_iterations=20,
        mu_init=RULES.mu_floor * 2.0,
        mu_min=RULES.mu_floor * 2.0,
        mu_max=RULES.mu_ceiling * 2.0,
    )
    sampler = dict(num_samples=128, noise_sigma=s2)
    temperature = dict(temperature="normalized", lambda_=0.1)
    beta = RULES.beta_scale * s2 * 2.0  # 0.5
    assert rule_settings(pendulum, "mppi") == {**sampler, **temperature}
    assert rule_settings(pendulum, "into") == {
        **sampler,
        **temperature,
        "beta": beta,
        **ilqg,
    }
    assert rule_settings(pendulum, "naive") == {**sampler, **temperature, **ilqg}
    assert rule_settings(pendulum, "ilqg") == ilqg
    assert rule_settings(pendulum, "into-adaptive") == {**sampler, "beta": beta, **ilqg}
    assert rule_settings(pendulum, "ps") == {**sampler, **ilqg}
    assert rule_settings(pendulum, "cem") == {**sampler, "num_elites": 13, "min_std": 0.1}
    assert rule_settings(pendulum, "gradshoot") == {"learning_rate": 0.05}
    assert rule_settings(pendulum, "my-own-method") == ilqg  # a user's: the iLQG rule
    assert rule_settings(pendulum, "into", only=["samples", "beta"]) == {
        "num_samples": 128,
        "beta": beta,
    }
    # A user's Rules change what follows from them, and only that.
    mine = Rules(num_samples=64, noise_fraction=0.2, elite_fraction=0.25)
    assert rule_settings(pendulum, "cem", rules=mine) == {
        "num_samples": 64,
        "noise_sigma": pytest.approx(0.04),
        "num_elites": 16,
        "min_std": pytest.approx(0.04),
    }


def test_the_push_t_s_settings_follow_its_control_range_and_cost_units(push_t):
    # ctrlrange -0.3 0.3 (half range 0.3); a full control costs 1: w_u = 1 / 0.3^2.
    h = control_curvature(push_t)
    assert h == pytest.approx(2.0 / 0.3**2, rel=1e-5)
    got = rule_settings(push_t, "into")
    assert got["noise_sigma"] == pytest.approx((0.5 * 0.3) ** 2)  # 0.0225
    assert got["beta"] == pytest.approx(0.0225 * h, rel=1e-5)
    assert got["mu_init"] == got["mu_min"] == pytest.approx(1e-6 * h, rel=1e-5)
    assert rule_settings(push_t, "gradshoot") == {"learning_rate": pytest.approx(0.015)}
    assert rule_settings(push_t, "cem")["min_std"] == pytest.approx(0.03)
    # Each value's rule and formula, with the task's numbers.
    why = explain_rules(push_t, "into")
    assert why["noise_sigma"].rule == "noise" and "u_upper - u_lower" in why["noise_sigma"].how
    assert why["beta"].rule == "beta" and f"{h:.6g}" in why["beta"].how


def test_a_control_without_bounds_takes_the_fallback_std(pendulum):
    import copy

    free = copy.copy(pendulum)
    free.u_lower = np.array([-np.inf])
    free.u_upper = np.array([np.inf])
    assert rules.half_ranges(free, 2.0).tolist() == [2.0]
    assert rule_settings(free, "mppi", only=["noise"]) == {"noise_sigma": 1.0}
    assert rule_settings(free, "gradshoot") == {"learning_rate": 0.05}


# -- where each value comes from -------------------------------------------------------------
def test_hyperparameters_place_the_rules_and_explain_each_value(pendulum):
    cartpole = tasks.get("cartpole")
    # The paper's four keep their rows on the paper's tasks, in both presets.
    for name in PAPER_TASKS:
        task = cartpole if name == "cartpole" else tasks.get(name)
        for method in methods.paper_methods():
            for preset in methods.presets(method):
                row = methods.task_settings(task, method)
                table = methods.RECOMMENDED if preset == "recommended" else methods.PAPER_VALUES
                overlay = table.get(method, {})
                got = into_jax.hyperparameters(method, task, preset=preset)
                assert got == {**row, **overlay}, (name, method, preset)
    # Beyond the paper: the rules by default, the table's row (MPPI's K) as "paper".
    assert into_jax.hyperparameters("ps", cartpole) == {"num_samples": 128, "noise_sigma": 0.25}
    assert into_jax.hyperparameters("ps", cartpole, preset="paper")["num_samples"] == 3
    why = into_jax.explain_hyperparameters("cem", cartpole)
    assert why["num_samples"] == methods.Setting(128, "rule", "samples: RULES.num_samples")
    assert why["noise_sigma"].source == "rule"  # the rule's 0.25 over the row's 0.25
    assert why["alpha"] == methods.Setting(0.0, "default", "cem")
    paper = into_jax.explain_hyperparameters("cem", cartpole, preset="paper")
    assert paper["num_samples"] == methods.Setting(3, "table", "SETTINGS('cartpole', 'cem')")
    why = into_jax.explain_hyperparameters("into-adaptive", cartpole)
    assert why["candidates"] == methods.Setting(True, "preset", "recommended")
    assert why["beta"].value == pytest.approx(0.25 * control_curvature(cartpole))
    assert "iterations" not in into_jax.hyperparameters("into-adaptive", cartpole)  # the row's
    # On a task without settings: the rules beneath, presets and keywords over them.
    why = into_jax.explain_hyperparameters("into", pendulum, lambda_=0.3)
    assert why["lambda_"] == methods.Setting(0.3, "override", "keyword")
    assert why["candidates"].source == "preset" and why["beta"].source == "rule"
    assert why["tol"].source == "default" and why["tol"].detail == "ILQGParams"
    assert {k: v.value for k, v in why.items() if v.source != "default"} == (
        into_jax.hyperparameters("into", pendulum, lambda_=0.3)
    )
    assert {k for k, v in why.items() if v.source == "rule"} >= ILQG_RULE
    assert set(why) <= set(methods.valid_keys("into"))
    own = tasks.get("pendulum", defaults={"mppi": {"num_samples": 7}})
    assert into_jax.hyperparameters("mppi", own) == {"num_samples": 7}
    assert methods.own_settings(own, "mppi") == "task"
    assert methods.own_settings(own, "ilqg") is None
    assert methods.own_settings(cartpole, "ilqg") == "table"


@pytest.mark.parametrize(
    "call, error, match",
    [
        (lambda t: rule_settings("pendulum", "mppi"), TypeError, "^task: expected an into_jax"),
        (lambda t: rule_settings(t, 3), TypeError, "^method: expected"),
        (lambda t: rule_settings(t, "mppi", rules={}), TypeError, "^rules: expected"),
        (lambda t: rule_settings(t, "mppi", rules=Rules(num_samples=1)), ValueError,
         r"^rules.num_samples: must be an integer >= 2"),
        (lambda t: rule_settings(t, "mppi", rules=Rules(lambda_n=0.0)), ValueError,
         r"^rules.lambda_n: must be a finite number > 0"),
        (lambda t: rule_settings(t, "cem", rules=Rules(elite_fraction=2.0)), ValueError,
         r"^rules.elite_fraction: must be <= 1"),
        (lambda t: rule_settings(t, "mppi", only=["nosie"]), ValueError, r"^only: unknown rules"),
        (lambda t: rule_settings(t, "mppi", only="noise"), TypeError, "^only: expected"),
        (lambda t: control_curvature(None), TypeError, "^task: expected"),
        (lambda t: rules.half_ranges(t, -1.0), ValueError, "^fallback: must be"),
        (lambda t: into_jax.explain_hyperparameters("nope", t), ValueError, "^method: unknown"),
        (lambda t: into_jax.explain_hyperparameters("ps", t, preset="best"), ValueError,
         "^preset: ps has the presets paper, recommended"),
        (lambda t: methods.own_settings(t, "nope"), ValueError, "^method: unknown"),
    ],
)  # fmt: skip
def test_bad_input_is_refused_naming_the_argument(pendulum, call, error, match):
    with pytest.raises(error, match=match):
        call(pendulum)


# -- scaling the costs -----------------------------------------------------------------------
@pytest.fixture(scope="module")
def pendulums():
    """The pendulum at T = 10, and the same with every cost multiplied by SCALE."""
    weights = tasks.default_config("pendulum")
    keys = ("angle_weight", "control_weight", "terminal_weight", "terminal_omega_weight")
    scaled = {k: SCALE * weights[k] for k in keys}
    return tasks.get("pendulum", horizon=10), tasks.get("pendulum", horizon=10, **scaled)


def _decisions(task, method, steps=3):
    """``(u [steps, nu], weights [steps, K] or None)`` of ``steps`` control steps from x0
    at the rules' defaults, one compiled step (fast_jit) per task."""
    ctrl = into_jax.make_controller(method, task)
    step = fast_jit(ctrl.step)
    state, x = ctrl.init(), jnp.asarray(task.x0, jnp.float32)
    us, ws = [], []
    for i in range(steps):
        u, state, info = step(state, x, jax.random.PRNGKey(i))
        us.append(np.asarray(u))
        ws.append(np.asarray(info.weights) if hasattr(info, "weights") else None)
        x = x + jnp.asarray([0.01, 0.05], jnp.float32) * (i + 1)  # a few states, not a plant
    return np.stack(us), ws


@pytest.mark.parametrize("method", ["mppi", "into", "into-adaptive"])
def test_scaling_the_costs_by_1000_leaves_the_sampler_s_decisions_unchanged(pendulums, method):
    plain, scaled = pendulums
    assert control_curvature(scaled) == pytest.approx(SCALE * control_curvature(plain))
    got = into_jax.hyperparameters(method, scaled)
    want = into_jax.hyperparameters(method, plain)
    # Only the settings in the cost's units scale (beta, mu): the rest are the same.
    for key in want:
        if key in ("beta", "mu_init", "mu_min", "mu_max"):
            assert got[key] == pytest.approx(SCALE * want[key], rel=1e-5), key
        else:
            assert got[key] == want[key], key
    u_plain, w_plain = _decisions(plain, method)
    u_scaled, w_scaled = _decisions(scaled, method)
    np.testing.assert_allclose(u_scaled, u_plain, atol=1e-4, rtol=1e-3)
    for a, b in zip(w_plain, w_scaled, strict=True):
        np.testing.assert_allclose(b, a, atol=1e-4)
        assert np.argmax(a) == np.argmax(b)


def test_at_the_raw_temperature_scaling_the_costs_changes_mppi_s_weights(pendulums):
    # The control for the test above: the paper's lambda in the cost's units is not
    # free of the scale (at 1000x the weights collapse onto the best sample).
    plain, scaled = pendulums
    ws = []
    for task in (plain, scaled):
        ctrl = into_jax.make_controller("mppi", task, temperature="raw", lambda_=10.0)
        _, _, info = fast_jit(ctrl.step)(
            ctrl.init(), jnp.asarray(task.x0, jnp.float32), jax.random.PRNGKey(0)
        )
        ws.append(np.asarray(info.weights))
    assert 1.0 / np.sum(ws[0] ** 2) > 2.0 * (1.0 / np.sum(ws[1] ** 2))
