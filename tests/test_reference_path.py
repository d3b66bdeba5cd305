"""The circle path in joint space, its derivatives and the speed laws."""

import numpy as np
import pytest

from systems.reference_path import CirclePath, TwoLinkKinematics
from tests import paper_model

ARM = TwoLinkKinematics(l1=0.5, l2=0.5, base=np.zeros(2), elbow=1)


def make_dut(direction="counterclockwise", speed_law="task", elbow=1):
    kin = TwoLinkKinematics(l1=0.5, l2=0.5, base=np.zeros(2), elbow=elbow)
    return CirclePath(
        center=[0.5, 0.0],
        radius=0.3,
        kinematics=kin,
        direction=direction,
        speed=0.5,
        speed_law=speed_law,
    )


def test_initial_configuration_of_the_paper():
    # PAPER_NOTES: x(0) = (0.92, -0.21) gives q(0) = (-0.5617, 0.6745) rad.
    np.testing.assert_allclose(
        ARM.inverse(np.array([0.92, -0.21])), [-0.5617, 0.6745], atol=5e-5
    )


@pytest.mark.parametrize("direction", ["counterclockwise", "clockwise"])
@pytest.mark.parametrize("elbow", [1, -1])
def test_phi_traces_the_circle(direction, elbow):
    dut = make_dut(direction=direction, elbow=elbow)
    sense = 1.0 if direction == "counterclockwise" else -1.0
    for r in np.linspace(0.0, 2 * np.pi, 17):
        phi = dut.phi(r)
        expected = np.array([0.5 + 0.3 * np.cos(r), 0.3 * sense * np.sin(r)])
        np.testing.assert_allclose(
            paper_model.forward_kinematics(phi), expected, atol=1e-14
        )
        assert np.sign(phi[1]) == elbow


@pytest.mark.parametrize("direction", ["counterclockwise", "clockwise"])
@pytest.mark.parametrize("speed_law", ["task", "joint"])
def test_derivatives_match_finite_differences(direction, speed_law):
    # Central differences with h = 1e-5: truncation ~h^2 |phi'''| ~ 1e-9.
    dut = make_dut(direction=direction, speed_law=speed_law)
    h = 1e-5
    for r in np.linspace(0.1, 2 * np.pi, 11):
        point = dut.evaluate(r)
        plus, minus = dut.evaluate(r + h), dut.evaluate(r - h)
        np.testing.assert_allclose(
            point.dphi, (plus.phi - minus.phi) / (2 * h), atol=1e-8
        )
        np.testing.assert_allclose(
            point.ddphi, (plus.dphi - minus.dphi) / (2 * h), atol=1e-7
        )
        np.testing.assert_allclose(point.dv, (plus.v - minus.v) / (2 * h), atol=1e-7)


def test_phi_is_continuous_and_periodic():
    dut = make_dut()
    r = np.linspace(0.0, 2 * np.pi, 2001)
    phis = np.array([dut.phi(x) for x in r])
    assert np.max(np.abs(np.diff(phis, axis=0))) < 0.01
    np.testing.assert_allclose(phis[0], phis[-1], atol=1e-12)


def test_task_speed_law_gives_end_effector_speed():
    # speed_law task: ||J phi' v|| = v_d = 0.5 m/s, and v = v_d / R = 5/3 rad/s.
    dut = make_dut(speed_law="task")
    for r in np.linspace(0.0, 2 * np.pi, 9):
        point = dut.evaluate(r)
        np.testing.assert_allclose(point.v, 0.5 / 0.3, rtol=1e-14)
        xdot = paper_model.jacobian(point.phi) @ point.dphi * point.v
        np.testing.assert_allclose(np.linalg.norm(xdot), 0.5, rtol=1e-12)


def test_joint_speed_law_is_eq_11():
    # (11) as printed: v = v_d / ||dphi/dr||, i.e. ||qdot|| = v_d.
    dut = make_dut(speed_law="joint")
    for r in np.linspace(0.0, 2 * np.pi, 9):
        point = dut.evaluate(r)
        np.testing.assert_allclose(
            np.linalg.norm(point.dphi * point.v), 0.5, rtol=1e-12
        )


def test_unreachable_point_is_refused():
    with pytest.raises(ValueError, match="out of reach"):
        ARM.inverse(np.array([1.2, 0.0]))
    with pytest.raises(ValueError, match="singular"):
        ARM.inverse(np.array([1.0, 0.0]))
