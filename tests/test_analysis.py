"""Scalar conversion, linearisation and rates (diagrams/analysis.py)."""

import numpy as np
import pytest
from pydrake.autodiffutils import AutoDiffXd, ExtractGradient

from diagrams.analysis import (
    DiscreteStateError,
    error_system_rates,
    linearize,
    linearize_frozen_path,
    make_analysis_diagram,
)
from diagrams.path_tracking import (
    initial_configuration,
    make_path_tracking_diagram,
    set_initial_conditions,
)


def load_example(name):
    from diagrams.scenario import load_scenario
    from tests.conftest import REPO

    return load_scenario(REPO / "models" / name, check_navigation_function=False)


@pytest.mark.parametrize(
    "name",
    [
        "paper_experiment.yaml",
        "spatial_arm.yaml",
        "mobile_base.yaml",
        "paper_arm_spline.yaml",
        "panda.yaml",
    ],
)
def test_autodiff_diagram_derivatives_match_finite_differences(name):
    # Every model and path kind: the AutoDiffXd diagram goes through the
    # generic inverse kinematics (one Newton step in AutoDiffXd), the plant's
    # AutoDiffXd copy and the gravity compensation.
    scenario = load_example(name)
    diagram, handles = make_analysis_diagram(scenario)
    context = diagram.CreateDefaultContext()
    q0, r0 = initial_configuration(scenario, handles)
    set_initial_conditions(diagram, handles, context, q0, r0)
    context.SetTime(0.7)
    x = context.get_continuous_state_vector().CopyToVector()
    nq = handles.plant.num_positions()
    x[nq : 2 * nq] = np.resize([0.3, -0.2, 0.1], nq)  # moving: all of (19) acts
    n = x.size

    dut = diagram.ToAutoDiffXd()
    context_ad = dut.CreateDefaultContext()
    context_ad.SetTime(AutoDiffXd(0.7))
    context_ad.SetContinuousState(
        np.array([AutoDiffXd(x[i], np.eye(n)[i]) for i in range(n)])
    )
    xdot_ad = dut.EvalTimeDerivatives(context_ad).CopyToVector()
    jacobian = ExtractGradient(xdot_ad)

    # Central differences of the double diagram, step 1e-6: truncation
    # ~1e-12 |f'''|, rounding ~1e-16 |f| / 1e-6; entries are O(1e2).
    h = 1e-6
    fd = np.zeros((n, n))
    for i in range(n):
        for sign in (1.0, -1.0):
            shifted = x.copy()
            shifted[i] += sign * h
            context.SetContinuousState(shifted)
            fd[:, i] += sign * diagram.EvalTimeDerivatives(context).CopyToVector()
        fd[:, i] /= 2 * h
    np.testing.assert_allclose(jacobian, fd, rtol=1e-5, atol=1e-6)


def test_linearize_refuses_discrete_state(paper_scenario):
    # The experiment diagram has a zero-order hold: Drake would abort.
    diagram, _ = make_path_tracking_diagram(paper_scenario)
    context = diagram.CreateDefaultContext()
    with pytest.raises(DiscreteStateError, match="discrete"):
        linearize(diagram, context)


@pytest.fixture(scope="module")
def frozen():
    from diagrams.scenario import load_scenario
    from tests.conftest import PAPER_SCENARIO

    scenario = load_scenario(PAPER_SCENARIO)
    return {k: linearize_frozen_path(scenario, k=k) for k in (1.0, 10.0, 100.0)}


def test_frozen_path_linearisation_is_hurwitz_in_q_qdot(frozen):
    for lin in frozen.values():
        assert np.all(lin.qv_eigenvalues.real < 0)
        # g and r are neutral: with v = 0, rdot = 0 and gdot is quadratic in
        # qbar_dot, so their rows of A vanish.
        np.testing.assert_allclose(lin.gr_eigenvalues, [0.0, 0.0], atol=1e-12)
        # Linearize (AutoDiffXd through the whole diagram) against the closed
        # form with the navigation function's Hessian 2 k Psi^(-1/kappa) I.
        np.testing.assert_allclose(
            lin.qv_eigenvalues, lin.predicted_eigenvalues, rtol=1e-9
        )


def test_local_rate_grows_with_k(frozen):
    # Corollary 1: the convergence rate is set by k.
    rates = [frozen[k].rate for k in (1.0, 10.0, 100.0)]
    assert rates[0] < rates[1] < rates[2]
    # Overdamped slow mode: rate ~ stiffness / damping grows ~linearly in k.
    np.testing.assert_allclose(rates[1] / rates[0], 10.0, rtol=0.02)


def test_error_system_floquet_rate_is_converged(paper_scenario):
    # RK4 on the variational equation: halving the step changes the slow
    # exponents by far less than 1e-6 1/s.
    coarse = error_system_rates(paper_scenario, steps=2000)
    fine = error_system_rates(paper_scenario, steps=4000)
    np.testing.assert_allclose(coarse.period, 2 * np.pi * 0.3 / 0.5, rtol=1e-9)
    np.testing.assert_allclose(coarse.rate, fine.rate, atol=1e-6)
    assert fine.rate > 0


def test_frozen_path_linearisation_of_the_spatial_arm_matches_the_closed_form():
    # With gravity cancelled by -tau_g(q), the target's linearisation is the
    # same closed form as for the paper's arm: AutoDiffXd through Newton's
    # inverse kinematics and CalcGravityGeneralizedForces must reproduce it.
    lin = linearize_frozen_path(load_example("spatial_arm.yaml"), r=1.0)
    assert np.all(lin.qv_eigenvalues.real < 0)
    np.testing.assert_allclose(lin.qv_eigenvalues, lin.predicted_eigenvalues, rtol=1e-9)
