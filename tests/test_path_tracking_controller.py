"""The controller LeafSystem: input (19), law (33), g-dynamics (28), rddot."""

import numpy as np
import pytest
from pydrake.autodiffutils import AutoDiffXd

from systems.navigation_function import SphereWorld
from systems.path_tracking_controller import (
    LOGGED_OUTPUTS,
    ControllerParameters,
    PathTrackingController,
    PathTrackingController_,
    beta,
    logged_output_sizes,
)
from systems.reference_path import CirclePath, TwoLinkKinematics
from tests import paper_model
from tests.conftest import make_arm_plant

WORLD = SphereWorld.make([0.5, 0.0], 0.5, [[0.5, 0.0], [0.9, -0.08]], [0.09, 0.025])


def make_dut(law="proposed", speed=0.5, friction=(0.0, 0.0)):
    kin = TwoLinkKinematics(l1=0.5, l2=0.5, base=np.zeros(2), elbow=1)
    path = CirclePath(center=[0.5, 0.0], radius=0.3, kinematics=kin, speed=speed)
    params = ControllerParameters(law=law, friction_coefficients=np.array(friction))
    return PathTrackingController(make_arm_plant(), "end_effector", path, WORLD, params)


def evaluate(dut, t, q, v, g, r):
    context = dut.CreateDefaultContext()
    context.SetTime(t)
    context.SetContinuousState([g, r])
    dut.get_input_port().FixValue(context, np.concatenate([q, v]))
    return context


STATES = [
    # (t, q, qdot, g, r): inside F, moving, with g < k and W below and above gamma4.
    (0.3, np.array([-0.5617, 0.6745]), np.array([0.2, -0.4]), 9.9, 1.0472),
    (2.0, np.array([-0.2, 1.2]), np.array([-0.5, 0.3]), 8.0, 2.5),
    (7.5, np.array([0.3, 1.6]), np.array([0.1, 0.7]), 4.0, 4.0),
]


def test_ports_and_state():
    dut = make_dut()
    assert dut.num_continuous_states() == 2
    assert dut.get_input_port().get_name() == "estimated_state"
    names = [dut.get_output_port(i).get_name() for i in range(dut.num_output_ports())]
    assert names == [
        "generalized_force",
        "navigation_value",
        "path_parameter",
        "path_speed",
        "reference_state",
        "g",
        "logged_outputs",
    ]


@pytest.mark.parametrize("scalar", ["float", "autodiff"])
def test_the_logged_outputs_are_the_five_ports_joined(scalar):
    # The diagram logs one port (split in C++ into the five loggers); it must
    # hold, bit for bit, what the five ports give, in LOGGED_OUTPUTS' order.
    dut = make_dut()
    if scalar == "autodiff":
        dut = dut.ToAutoDiffXd()
    sizes = [dut.GetOutputPort(name).size() for name in LOGGED_OUTPUTS]
    assert sizes == list(logged_output_sizes(2, 2))  # the two-link arm
    for t, q, v, g, r in STATES:
        context = dut.CreateDefaultContext()
        context.SetTime(t)
        context.SetContinuousState([g, r])
        dut.get_input_port().FixValue(context, np.concatenate([q, v]))
        joined = dut.GetOutputPort("logged_outputs").Eval(context)
        parts = [dut.GetOutputPort(name).Eval(context) for name in LOGGED_OUTPUTS]
        if scalar == "autodiff":
            joined = [x.value() for x in joined]
            parts = [[x.value() for x in part] for part in parts]
        np.testing.assert_array_equal(joined, np.concatenate(parts))


def test_beta_is_c1():
    # (35): beta(0) = 1, beta = 0 on [gamma4, k], continuous slope at gamma4.
    assert beta(0.0, 5.0) == (1.0, -0.4)
    assert beta(5.0, 5.0) == (0.0, 0.0)
    b_left, slope_left = beta(5.0 - 1e-9, 5.0)
    assert b_left < 1e-18 and abs(slope_left) < 1e-9


@pytest.mark.parametrize("t, q, v, g, r", STATES)
def test_output_is_input_19_with_paper_model(t, q, v, g, r):
    dut = make_dut()
    context = evaluate(dut, t, q, v, g, r)
    terms = dut.EvalControlTerms(context)
    point = dut.path.evaluate(r)
    params = dut.params
    W = terms.W
    # (33) with Corollary 1, written out independently.
    b = max(0.0, 1.0 - W / params.gamma4) ** 2 if W < params.gamma4 else 0.0
    rdot = (
        point.v
        * b
        * (1 - np.exp(-params.gamma1 * t))
        * (params.k - g)
        / ((params.k - g) + params.gamma2 * W**params.gamma3)
    )
    np.testing.assert_allclose(terms.rdot, rdot, rtol=1e-13, atol=1e-15)
    phi_dot = point.dphi * terms.rdot
    phi_ddot = point.ddphi * terms.rdot**2 + point.dphi * terms.rddot
    qbar_dot = v - phi_dot
    expected = (
        paper_model.mass_matrix(q) @ phi_ddot
        + paper_model.coriolis_matrix(q, v) @ phi_dot
        + paper_model.D @ phi_dot
        - terms.dW_dqbar
        - params.D1 @ qbar_dot
    )
    u = dut.GetOutputPort("generalized_force").Eval(context)
    np.testing.assert_allclose(u, expected, rtol=1e-12, atol=1e-12)
    # (28)
    gdot = -qbar_dot @ params.D2 @ qbar_dot + terms.dW_dphi @ point.dphi * terms.rdot
    derivatives = dut.EvalTimeDerivatives(context).CopyToVector()
    np.testing.assert_allclose(derivatives, [gdot, terms.rdot], rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(dut.GetOutputPort("g").Eval(context), [g])
    np.testing.assert_allclose(
        dut.GetOutputPort("path_parameter").Eval(context), [r, terms.rdot]
    )


def test_rdot_is_zero_at_start_and_frozen_near_obstacles():
    dut = make_dut()
    # (29): rdot(0) = 0 through the factor 1 - exp(-gamma1 t).
    context = evaluate(dut, 0.0, *STATES[0][1:])
    assert dut.EvalControlTerms(context).rdot == 0.0
    # W >= gamma4 gives beta = 0, hence rdot = 0 (32).
    context = evaluate(dut, 3.0, *STATES[0][1:])
    terms = dut.EvalControlTerms(context)
    assert terms.W > dut.params.gamma4 and terms.rdot == 0.0


@pytest.mark.parametrize("law", ["naive", "quadratic"])
def test_baseline_laws_follow_v(law):
    dut = make_dut(law=law)
    context = evaluate(dut, *STATES[1])
    terms = dut.EvalControlTerms(context)
    np.testing.assert_allclose(terms.rdot, 0.5 / 0.3, rtol=1e-14)
    if law == "quadratic":
        qbar = STATES[1][1] - dut.path.phi(STATES[1][4])
        np.testing.assert_allclose(terms.W, 10.0 * qbar @ qbar, rtol=1e-14)


def test_point_to_point_when_speed_is_zero():
    # v = 0: the path is frozen and (19) reduces to (12): u = -dW/dq - D1 qdot.
    dut = make_dut(speed=0.0)
    t, q, v, g, r = STATES[1]
    context = evaluate(dut, t, q, v, g, r)
    terms = dut.EvalControlTerms(context)
    assert terms.rdot == 0.0 and terms.rddot == 0.0
    u = dut.GetOutputPort("generalized_force").Eval(context)
    np.testing.assert_allclose(u, -terms.dW_dqbar - dut.params.D1 @ v, rtol=1e-13)


def test_friction_compensation_term():
    t, q, v, g, r = STATES[1]
    plain = make_dut()
    compensated = make_dut(friction=(0.4, 0.1))
    u0 = plain.GetOutputPort("generalized_force").Eval(evaluate(plain, t, q, v, g, r))
    u1 = compensated.GetOutputPort("generalized_force").Eval(
        evaluate(compensated, t, q, v, g, r)
    )
    np.testing.assert_allclose(u1 - u0, [0.4, 0.1] * np.tanh(v / 0.01), rtol=1e-13)


def test_scalar_conversion_to_autodiff():
    dut = make_dut()
    dut_ad = dut.ToAutoDiffXd()
    assert isinstance(dut_ad, PathTrackingController_[AutoDiffXd])
    t, q, v, g, r = STATES[1]
    context = dut_ad.CreateDefaultContext()
    context.SetTime(t)
    x = np.concatenate([q, v])
    # Seed derivatives with respect to the input (q, qdot).
    x_ad = np.array([AutoDiffXd(x[i], np.eye(4)[i]) for i in range(4)])
    context.SetContinuousState([AutoDiffXd(g), AutoDiffXd(r)])
    dut_ad.get_input_port().FixValue(context, x_ad)
    u_ad = dut_ad.GetOutputPort("generalized_force").Eval(context)
    jacobian = np.array([u.derivatives() for u in u_ad])
    # Central differences on the double system, step 1e-6.
    h = 1e-6
    fd = np.zeros((2, 4))
    for i in range(4):
        e = np.eye(4)[i] * h
        plus = dut.GetOutputPort("generalized_force").Eval(
            evaluate(dut, t, (x + e)[:2], (x + e)[2:], g, r)
        )
        minus = dut.GetOutputPort("generalized_force").Eval(
            evaluate(dut, t, (x - e)[:2], (x - e)[2:], g, r)
        )
        fd[:, i] = (plus - minus) / (2 * h)
    np.testing.assert_allclose(jacobian, fd, rtol=1e-5, atol=1e-5)
    u = dut.GetOutputPort("generalized_force").Eval(evaluate(dut, t, q, v, g, r))
    np.testing.assert_allclose([ui.value() for ui in u_ad], u, rtol=1e-14)
