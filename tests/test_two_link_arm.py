"""The URDF arm against the paper's closed-form model (Example 1)."""

import numpy as np
import pytest

from systems.path_tracking_controller import joint_damping
from tests import paper_model
from tests.conftest import make_arm_plant


@pytest.fixture(scope="module")
def dut():
    return make_arm_plant()


def random_states(n, seed=0):
    rng = np.random.default_rng(seed)
    return rng.uniform(-np.pi, np.pi, (n, 2)), rng.uniform(-3.0, 3.0, (n, 2))


def bias(plant, context, v):
    plant.SetVelocities(context, v)
    return plant.CalcBiasTerm(context)


def test_structure(dut):
    assert dut.num_positions() == 2 and dut.num_actuators() == 2
    np.testing.assert_array_equal(dut.MakeActuationMatrix(), np.eye(2))
    # D is the paper's diag(d1, d2), read from <dynamics damping>.
    np.testing.assert_array_equal(joint_damping(dut), paper_model.D)


def test_mass_matrix_and_bias_match_paper(dut):
    context = dut.CreateDefaultContext()
    for q, v in zip(*random_states(20), strict=True):
        dut.SetPositions(context, q)
        dut.SetVelocities(context, v)
        # Tolerance: both are exact formulas, so only rounding (entries ~1).
        np.testing.assert_allclose(
            dut.CalcMassMatrix(context), paper_model.mass_matrix(q), atol=1e-13
        )
        np.testing.assert_allclose(
            dut.CalcBiasTerm(context),
            paper_model.coriolis_matrix(q, v) @ v,
            atol=1e-13,
        )


def test_polarization_identity_gives_paper_coriolis(dut):
    # C(q, v) w = (b(v + w) - b(v - w)) / 4 with b(v) = CalcBiasTerm at v.
    context = dut.CreateDefaultContext()
    rng = np.random.default_rng(1)
    for q, v in zip(*random_states(20, seed=2), strict=True):
        w = rng.uniform(-3.0, 3.0, 2)
        dut.SetPositions(context, q)
        polarized = (bias(dut, context, v + w) - bias(dut, context, v - w)) / 4.0
        np.testing.assert_allclose(
            polarized, paper_model.coriolis_matrix(q, v) @ w, atol=1e-13
        )


def test_mdot_equals_c_plus_c_transpose(dut):
    # (2): Mdot = C + C^T, with Mdot from a central difference of Drake's M
    # along qdot (step 1e-6: truncation ~1e-12, rounding ~1e-10).
    context = dut.CreateDefaultContext()
    h = 1e-6
    for q, v in zip(*random_states(10, seed=3), strict=True):
        dut.SetPositions(context, q + h * v)
        m_plus = dut.CalcMassMatrix(context)
        dut.SetPositions(context, q - h * v)
        m_minus = dut.CalcMassMatrix(context)
        mdot = (m_plus - m_minus) / (2 * h)
        c = paper_model.coriolis_matrix(q, v)
        np.testing.assert_allclose(mdot, c + c.T, atol=2e-9)


def test_end_effector_is_the_tip_of_link_2(dut):
    context = dut.CreateDefaultContext()
    frame = dut.GetFrameByName("end_effector")
    for q, _ in zip(*random_states(10, seed=4), strict=True):
        dut.SetPositions(context, q)
        p = dut.CalcPointsPositions(context, frame, np.zeros(3), dut.world_frame())
        np.testing.assert_allclose(
            p[:2, 0], paper_model.forward_kinematics(q), atol=1e-15
        )
        assert abs(p[2, 0]) < 1e-15
