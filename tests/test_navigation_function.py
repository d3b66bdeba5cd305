"""The navigation function (26) and its gradients."""

import numpy as np
import pytest
from pydrake.autodiffutils import ExtractGradient, ExtractValue, InitializeAutoDiff

from systems.navigation_function import (
    SphereWorld,
    clearances,
    navigation_value_and_gradients,
    obstacle_functions,
    quadratic_value_and_gradients,
)
from systems.reference_path import TwoLinkKinematics
from tests import paper_model

K, KAPPA, LAM = 10.0, 8, 256.0
WORLD = SphereWorld.make([0.5, 0.0], 0.5, [[0.5, 0.0], [0.9, -0.08]], [0.09, 0.025])
ARM = TwoLinkKinematics(l1=0.5, l2=0.5, base=np.zeros(2), elbow=1)


def dut(qbar, phi, kappa=KAPPA, world=WORLD):
    q = qbar + phi
    return navigation_value_and_gradients(
        qbar,
        paper_model.forward_kinematics(q),
        paper_model.jacobian(q),
        world,
        kappa=kappa,
        lam=LAM,
        k=K,
    )


def random_points_in_F(n, seed, margin=0.0):
    """Joint positions whose end effector is inside F (rejection sampling)."""
    rng = np.random.default_rng(seed)
    points = []
    while len(points) < n:
        p = rng.uniform([0.0, -0.5], [1.0, 0.5])
        if np.min(clearances(p, WORLD)) > margin and abs(ARM.reach_cosine(p)) < 0.99:
            points.append(ARM.inverse(p))
    return np.array(points)


def direct_formula(qbar, phi):
    """(26) written out plainly, for points where nothing overflows."""
    x = paper_model.forward_kinematics(qbar + phi)
    o = [
        0.25 - np.sum((x - [0.5, 0.0]) ** 2),
        np.sum((x - [0.5, 0.0]) ** 2) - 0.09**2,
        np.sum((x - [0.9, -0.08]) ** 2) - 0.025**2,
    ]
    psi = LAM * np.prod(o)
    s = qbar @ qbar
    return K * s / (s**KAPPA + psi) ** (1.0 / KAPPA)


def test_obstacle_functions_signs():
    values, _ = obstacle_functions(np.array([0.5, 0.3]), WORLD)
    np.testing.assert_allclose(
        values, [0.25 - 0.09, 0.09 - 0.0081, 0.4**2 + 0.38**2 - 0.025**2]
    )
    np.testing.assert_allclose(clearances(np.array([0.5, 0.3]), WORLD)[:2], [0.2, 0.21])


def test_value_matches_direct_formula():
    qs = random_points_in_F(30, seed=0)
    phis = random_points_in_F(30, seed=1, margin=0.03)
    for q, phi in zip(qs, phis, strict=True):
        W = dut(q - phi, phi)[0]
        np.testing.assert_allclose(W, direct_formula(q - phi, phi), rtol=1e-12)
        assert 0.0 <= W < K


def test_equals_k_on_the_boundary_of_F():
    # (nf2): U = 1 on the boundary, so kU = k. Points on each circle that the
    # arm reaches, with targets inside F.
    phi = ARM.inverse(np.array([0.8, 0.0]))
    for center, radius in zip(WORLD.centers, WORLD.radii, strict=True):
        for angle in np.linspace(0.0, 2 * np.pi, 13):
            p = center + radius * np.array([np.cos(angle), np.sin(angle)])
            if not abs(ARM.reach_cosine(p)) < 0.999:
                continue
            q = ARM.inverse(p)
            W = dut(q - phi, phi)[0]
            # Tolerance: O_i(f(q)) vanishes only to rounding (~1e-16), and U
            # differs from 1 by about Psi / s^kappa.
            np.testing.assert_allclose(W, K, rtol=1e-8)


def test_zero_at_the_target():
    phi = ARM.inverse(np.array([0.8, 0.0]))
    W, dqbar, dphi = dut(np.zeros(2), phi)
    assert W == 0.0
    np.testing.assert_array_equal(dqbar, [0.0, 0.0])
    np.testing.assert_array_equal(dphi, [0.0, 0.0])


@pytest.mark.parametrize("kappa", [1, 2, 8, 20])
def test_gradients_match_finite_differences(kappa):
    # Central differences, step 1e-6: truncation ~h^2 |W'''| < 1e-9, rounding
    # ~eps |W| / h ~ 1e-9, so atol 1e-6 leaves a wide margin.
    h = 1e-6
    qs = random_points_in_F(10, seed=kappa, margin=0.005)
    phis = random_points_in_F(10, seed=100 + kappa, margin=0.03)
    for q, phi in zip(qs, phis, strict=True):
        qbar = q - phi
        _, dqbar, dphi = dut(qbar, phi, kappa)
        for i in range(2):
            e = np.zeros(2)
            e[i] = h
            fd_qbar = (dut(qbar + e, phi, kappa)[0] - dut(qbar - e, phi, kappa)[0]) / (
                2 * h
            )
            fd_phi = (dut(qbar, phi + e, kappa)[0] - dut(qbar, phi - e, kappa)[0]) / (
                2 * h
            )
            np.testing.assert_allclose(dqbar[i], fd_qbar, rtol=1e-6, atol=1e-6)
            np.testing.assert_allclose(dphi[i], fd_phi, rtol=1e-6, atol=1e-6)


def test_autodiff_gradient_matches_analytic_gradient():
    q = random_points_in_F(1, seed=7)[0]
    phi = ARM.inverse(np.array([0.2, 0.0]))
    qbar_ad = InitializeAutoDiff(q - phi).ravel()
    q_ad = qbar_ad + phi
    W_ad, dqbar_ad, _ = navigation_value_and_gradients(
        qbar_ad, ARM.forward(q_ad), ARM.jacobian(q_ad), WORLD, kappa=KAPPA, lam=LAM, k=K
    )
    _, dqbar, _ = dut(q - phi, phi)
    np.testing.assert_allclose(
        ExtractGradient(np.array([W_ad])).ravel(), dqbar, rtol=1e-12
    )
    # At the target, the Hessian is 2 k Psi^(-1/kappa) I (the s^kappa term is
    # of higher order), which the linearisation at q = q_d relies on.
    zero = InitializeAutoDiff(np.zeros(2)).ravel()
    _, grad_ad, _ = navigation_value_and_gradients(
        zero,
        ARM.forward(zero + phi),
        ARM.jacobian(zero + phi),
        WORLD,
        kappa=KAPPA,
        lam=LAM,
        k=K,
    )
    values, _ = obstacle_functions(paper_model.forward_kinematics(phi), WORLD)
    psi = LAM * np.prod(values)
    np.testing.assert_allclose(
        ExtractGradient(grad_ad), 2 * K * psi ** (-1 / KAPPA) * np.eye(2), rtol=1e-12
    )
    np.testing.assert_array_equal(ExtractValue(grad_ad).ravel(), [0.0, 0.0])


def test_large_kappa_stays_finite():
    # s^kappa and Psi leave the double range long before U does.
    qs = random_points_in_F(20, seed=11)
    phi = ARM.inverse(np.array([0.8, 0.0]))
    for q in qs:
        W, dqbar, dphi = dut(q - phi, phi, kappa=200)
        assert (
            0.0 <= W <= K and np.all(np.isfinite(dqbar)) and np.all(np.isfinite(dphi))
        )


def test_quadratic_potential():
    W, dqbar, dphi = quadratic_value_and_gradients(np.array([0.1, -0.2]), k=K)
    np.testing.assert_allclose([W, *dqbar, *dphi], [K * 0.05, 2.0, -4.0, 0.0, 0.0])
