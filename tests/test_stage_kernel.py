"""One compiled call per stage (systems/stage_kernel.py) agrees with the
plant path.

With the chain model (the default) the controller computes its rate terms
and its force through systems/stage_kernel.py; with the stage switched off
(controller._stage = None) it takes the plant path: the path's evaluate, the
plant's points and Jacobians, the float kernel, the plant's M and bias term
and generalized_force, one Python call each. The chain's kinematics and
dynamics agree with the plant's to about 1e-15 relative (tests/
test_chain_model.py), so every term must agree to RELATIVE of its scale, at
states logged along a run of each kind of world and path: the two-link
circle's closed form (the paper), a tabulated path (the spatial arm),
collision spheres among shapes (the spatial arm's links) and a redundant arm
with joint limits (the Panda).
"""

import warnings

import numpy as np
import pytest

from systems import stage_kernel
from tests.conftest import REPO

RELATIVE = 1e-13
"""The chain's 1e-15 times the law's amplification: W's gradients divide by
A^(1/kappa) and the O_i, and (33)'s derivative by (k - g) + gamma2 W^gamma3,
each a factor up to about 1e2 along these runs. The largest difference
measured over the seven cases is 5.0e-15 (the naive law on the paper's arm),
20 times below."""


def assert_near(a, b, message):
    """|a - b| <= RELATIVE * max(1, max |b|), entry by entry."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    scale = max(1.0, float(np.max(np.abs(b)))) if b.size else 1.0
    assert np.all(np.abs(a - b) <= RELATIVE * scale), f"{message}: {a} against {b}"


FIELDS = (
    "W",
    "rdot",
    "gdot",
    "rddot",
    "qbar",
    "dW_dqbar",
    "dW_dphi",
    "qbar_dot",
    "phi",
    "phi_dot",
    "phi_ddot",
)


def _controllers(name, law):
    """Two controllers on the chain model for a scenario, and a short run's
    logged (t, x, (g, r)): the first computes through the stage kernel, the
    second through the plant."""
    from diagrams.path_tracking import make_path_tracking_diagram
    from diagrams.run_scenario import simulate
    from diagrams.scenario import load_scenario

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        scenario = load_scenario(
            REPO / "models" / name, check_navigation_function=False
        )
    scenario.implementation.chain_model = True
    scenario.controller.law = law
    run = simulate(scenario=scenario, duration=0.3).trajectory
    staged = make_path_tracking_diagram(scenario)[1].controller
    stepwise = make_path_tracking_diagram(scenario)[1].controller
    assert staged._stage is not None
    stepwise._stage = None
    return staged, stepwise, run


def _terms(controller, t, x, g_r):
    context = controller.CreateDefaultContext()
    controller.get_input_port().FixValue(context, x)
    context.SetTime(t)
    context.SetContinuousState(g_r)
    force = controller.GetOutputPort("generalized_force").Eval(context)
    derivatives = controller.EvalTimeDerivatives(context).CopyToVector()
    return controller.EvalControlTerms(context), force, derivatives


@pytest.mark.parametrize(
    "name, law",
    [
        ("paper_experiment.yaml", "proposed"),
        ("paper_experiment.yaml", "naive"),
        ("paper_experiment.yaml", "quadratic"),
        ("spatial_arm.yaml", "proposed"),
        ("spatial_arm_links.yaml", "proposed"),
        ("spatial_arm_links.yaml", "quadratic"),
        ("panda.yaml", "proposed"),
    ],
)
def test_the_stage_agrees_with_the_plant_path(name, law):
    staged, stepwise, run = _controllers(name, law)
    x = np.hstack([run.q, run.v])
    g_r = np.column_stack([run.g, run.r])
    rows = np.linspace(1, run.t.size - 1, 12).astype(int)
    for i in rows:
        a, force_a, xdot_a = _terms(staged, run.t[i], x[i], g_r[i])
        b, force_b, xdot_b = _terms(stepwise, run.t[i], x[i], g_r[i])
        at = f"at t = {run.t[i]}"
        for field in FIELDS:
            assert_near(getattr(a, field), getattr(b, field), f"{field} {at}")
        assert_near(a.point.v, b.point.v, f"v {at}")
        assert_near(a.point.dv, b.point.dv, f"dv {at}")
        assert_near(force_a, force_b, f"force {at}")
        assert_near(xdot_a, xdot_b, f"derivatives {at}")


def test_where_the_stage_declines_the_general_code_serves():
    # At phi(r) itself (qbar = 0) the float kernel declines, so the stage
    # returns KERNEL_DECLINED and the controller takes the general code: the
    # rate terms are then those of the plant path (W = 0 exactly).
    staged, stepwise, run = _controllers("paper_experiment.yaml", "proposed")
    r = float(run.r[-1])
    phi = staged.path.evaluate(r).phi
    x = np.concatenate([phi, np.zeros(2)])
    stage = staged._stage
    out = np.empty(stage.size)
    code = stage_kernel.sphere_rate_stage(
        1.0,
        phi.copy(),
        np.zeros(2),
        0.5,
        r,
        stage.path_kind,
        stage.path_constants,
        *stage.no_point,
        *stage.arguments,
        np.empty(stage.points_shape),
        np.empty(stage.jacobians_shape),
        False,
        out,
        stage.force_arguments,
        False,
        np.empty(0),
    )
    assert code == stage_kernel.KERNEL_DECLINED
    a = _terms(staged, 1.0, x, [0.5, r])[0]
    b = _terms(stepwise, 1.0, x, [0.5, r])[0]
    assert a.W == b.W == 0.0
    assert_near(a.dW_dqbar, b.dW_dqbar, "dW/dqbar at qbar = 0")


def test_a_circle_point_out_of_reach_is_declined_and_named():
    # The two-link circle's closed form refuses a point beyond the arm's
    # reach (PATH_DECLINED); the controller then evaluates the path in
    # Python, whose ValueError names the point.
    staged, _, run = _controllers("paper_experiment.yaml", "proposed")
    stage = staged._stage
    assert stage.path_kind == stage_kernel.TWO_LINK_CIRCLE
    constants = stage.path_constants.copy()
    constants[2] = 10.0  # a radius of 10 m: every point is out of reach
    q, v = run.q[5], run.v[5]
    code = stage_kernel.sphere_rate_stage(
        1.0,
        q,
        v,
        float(run.g[5]),
        float(run.r[5]),
        stage.path_kind,
        constants,
        *stage.no_point,
        *stage.arguments,
        np.empty(stage.points_shape),
        np.empty(stage.jacobians_shape),
        False,
        np.empty(stage.size),
        stage.force_arguments,
        False,
        np.empty(0),
    )
    assert code == stage_kernel.PATH_DECLINED


def test_kept_terms_are_never_overwritten():
    # Each context's terms live in arrays the next evaluation overwrites;
    # EvalControlTerms hands out copies, which keep their values.
    staged, _, run = _controllers("paper_experiment.yaml", "proposed")
    x = np.hstack([run.q, run.v])
    context = staged.CreateDefaultContext()
    staged.get_input_port().FixValue(context, x[3])
    context.SetTime(run.t[3])
    context.SetContinuousState([run.g[3], run.r[3]])
    kept = staged.EvalControlTerms(context)
    copy = {field: np.copy(getattr(kept, field)) for field in FIELDS}
    staged.get_input_port().FixValue(context, x[9])
    context.SetTime(run.t[9])
    context.SetContinuousState([run.g[9], run.r[9]])
    later = staged.EvalControlTerms(context)
    assert later is not kept and later.W != kept.W
    for field in FIELDS:
        np.testing.assert_array_equal(getattr(kept, field), copy[field])


@pytest.mark.parametrize("name", ["paper_experiment.yaml", "spatial_arm_links.yaml"])
def test_robot_points_at_the_latest_stage_are_that_stage_s(name):
    # The free-space monitor's witness asks robot_points(q) at the end of a
    # step, where the integrator's last stage evaluated the controller: the
    # stage's points serve it (no kinematics update), and they are the
    # chain's positions at q.
    staged, _, run = _controllers(name, "proposed")
    x = np.hstack([run.q, run.v])
    i = run.t.size // 2
    _terms(staged, run.t[i], x[i], [run.g[i], run.r[i]])
    q = x[i, : run.q.shape[1]]
    updates = staged.kinematics_updates
    got = staged.robot_points(q.copy())
    assert staged.kinematics_updates == updates
    expected = staged._chain.positions(q)
    if got.ndim == 1:  # a SphereWorld: the end effector alone
        expected = expected[0]
    np.testing.assert_array_equal(got, expected)
    # at another q the points are computed afresh (one update)
    other = q + 0.01
    np.testing.assert_array_equal(
        np.atleast_2d(staged.robot_points(other)),
        staged._chain.positions(other)[: np.atleast_2d(got).shape[0]],
    )
    assert staged.kinematics_updates == updates + 1
    # and the next stage at that q reuses them, with the same terms as a
    # controller that computes them itself
    y = x[i].copy()
    y[: q.size] = other
    a = _terms(staged, run.t[i], y, [run.g[i], run.r[i]])
    assert staged.kinematics_updates == updates + 1
    fresh, _, _ = _controllers(name, "proposed")
    b = _terms(fresh, run.t[i], y, [run.g[i], run.r[i]])
    np.testing.assert_array_equal(a[1], b[1])
    np.testing.assert_array_equal(a[2], b[2])


def _cbf_controllers(friction=False):
    """The cbf_qp law's controller of the paper scenario with the chain model
    and without (the plant's kinematics and dynamics); with `friction`, the
    plant has Coulomb friction and the law compensates it."""
    from diagrams.path_tracking import make_path_tracking_diagram
    from diagrams.scenario import load_scenario

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        scenario = load_scenario(
            REPO / "models" / "paper_experiment.yaml", check_navigation_function=False
        )
    scenario.controller.law = "cbf_qp"
    if friction:
        scenario.implementation.coulomb_friction = [0.3, 0.1]
        scenario.implementation.friction_compensation = True
    scenario.implementation.chain_model = False
    plant_path = make_path_tracking_diagram(scenario)[1].controller
    scenario.implementation.chain_model = True
    chain_path = make_path_tracking_diagram(scenario)[1].controller
    assert chain_path._chain is not None and plant_path._chain is None
    return chain_path, plant_path


@pytest.mark.parametrize("friction", [False, True])
def test_compiled_barrier_rows_are_the_plants(friction):
    # sphere_barrier_stage computes cbf_qp_controller.barrier_rows from the
    # chain's f(q), J, Jdot v, M, bias term and tau_g, and solves with M by
    # Cholesky instead of LU: against the plant path they differ by the
    # chain's rounding (below 1e-14 relative, tests/test_chain_model.py)
    # times M's condition number (below 1e2 for the paper's arm): 1e-11
    # relative to each row's scale (measured: 5e-15 over 200 states).
    chained, plant_path = _cbf_controllers(friction)
    assert chained.params.compensates_friction is friction
    rng = np.random.default_rng(7)
    checked = 0
    while checked < 20:
        q = rng.uniform(-np.pi, np.pi, 2)
        v = rng.normal(scale=2.0, size=2)
        p = chained._chain.positions(q)[0]
        if np.min(factor_values_at(chained.world, p)) <= 1e-4:
            continue  # outside F or near a circle
        a = chained._chain_barrier_terms(q, v)
        b = plant_path.barrier_terms(q, v)
        assert a is not None
        for name in ("A", "b", "h", "h_dot", "h_ddot_free"):
            got, expected = getattr(a, name), getattr(b, name)
            scale = max(1.0, float(np.abs(expected).max()))
            np.testing.assert_allclose(got, expected, rtol=0, atol=1e-11 * scale)
        checked += 1


def test_compiled_barrier_rows_decline_near_a_circle():
    # Within 1e-6 relative of a circle barrier_rows refines O_i exactly;
    # the compiled rows decline there and the plant path serves.
    chained, plant_path = _cbf_controllers()
    world = chained.world
    kinematics = chained.path.kinematics
    # the end effector 1e-9 m outside obstacle 1
    center, radius = world.centers[1], world.radii[1]
    x = center + (radius + 1e-9) * np.array([1.0, 0.0])
    q = kinematics.inverse(x, 0.0)
    v = np.array([0.3, -0.2])
    assert chained._chain_barrier_terms(q, v) is None
    rows = chained.barrier_terms(q, v)
    expected = plant_path.barrier_terms(q, v)
    np.testing.assert_array_equal(rows.h, expected.h)


def factor_values_at(world, p):
    """O_i(p) / (rho_i^2 + ||p - p_i||^2) of a SphereWorld: how far, relative
    to the scale of its rounding, p is from each circle (negative outside)."""
    squared = np.sum((p - world.centers) ** 2, axis=1)
    return world.signs * (squared - world.radii**2) / (world.radii**2 + squared)


@pytest.mark.parametrize(
    "name",
    [
        "paper_arm_shapes.yaml",
        "spatial_arm_links.yaml",
        "panda.yaml",
        "mobile_base_room.yaml",
    ],
)
def test_compiled_pair_barrier_rows_are_the_plants(name):
    # pairs_barrier_stage computes cbf_qp_controller.pair_barrier_rows (every
    # (point, shape) pair, superellipsoids among them, and the Panda's joint
    # limits) from the chain's points, Jacobians, Jdot v, M, bias term and
    # tau_g, with pair_factor's scaling (t = max |w_j| for shape_function's
    # power of two) and the Hessian's quadratic form summed directly. Both
    # round at about 1e-15 relative, and M^-1 may amplify that by its
    # condition number: 1e-12 of each row's scale, where the largest
    # difference measured at these states is 2.4e-15 (the spatial arm).
    from diagrams.path_tracking import make_path_tracking_diagram
    from diagrams.run_scenario import simulate
    from diagrams.scenario import load_scenario

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        scenario = load_scenario(
            REPO / "models" / name, check_navigation_function=False
        )
    run = simulate(scenario=scenario, duration=0.3).trajectory
    scenario.controller.law = "cbf_qp"
    scenario.implementation.chain_model = False
    plant_path = make_path_tracking_diagram(scenario)[1].controller
    scenario.implementation.chain_model = True
    chained = make_path_tracking_diagram(scenario)[1].controller
    assert chained._chain is not None and chained._model_points is not None
    rng = np.random.default_rng(3)
    for i in np.linspace(0, run.t.size - 1, 8).astype(int):
        q = run.q[i]
        v = run.v[i] + rng.normal(scale=0.5, size=q.size)
        a = chained._chain_barrier_terms(q, v)
        b = plant_path.barrier_terms(q, v)
        for field in ("A", "b", "h", "h_dot", "h_ddot_free"):
            got, expected = getattr(a, field), getattr(b, field)
            scale = max(1.0, float(np.abs(expected).max()))
            np.testing.assert_allclose(
                got, expected, rtol=0, atol=1e-12 * scale, err_msg=field
            )
