"""The held loop's one-period map (systems/sampled_loop.py)."""

import numpy as np
import pytest

from systems.sampled_loop import expm, held_loop_spectral_radius


def test_expm_against_closed_forms():
    # exp of a rotation generator and of a nilpotent matrix, exactly known.
    theta = 2.7
    rotation = expm(np.array([[0.0, -theta], [theta, 0.0]]))
    np.testing.assert_allclose(
        rotation,
        [[np.cos(theta), -np.sin(theta)], [np.sin(theta), np.cos(theta)]],
        atol=1e-14,
    )
    nilpotent = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, 0.0]]) * 40.0
    np.testing.assert_allclose(
        expm(nilpotent), np.eye(3) + nilpotent + nilpotent @ nilpotent / 2, rtol=1e-13
    )


def one_period_by_integration(M, D, D1, K, T, tau, steps=4000):
    """The one-period map, integrated by RK4 with u held from the start."""
    n = M.shape[0]
    Minv = np.linalg.inv(M)
    size = 3 * n if tau > 0 else 2 * n
    columns = []
    for i in range(size):
        z0 = np.zeros(size)
        z0[i] = 1.0
        v_f0 = z0[2 * n :] if tau > 0 else z0[n : 2 * n]
        u = -K @ z0[:n] - D1 @ v_f0

        def f(z, u=u):
            dz = np.empty_like(z)
            dz[:n] = z[n : 2 * n]
            dz[n : 2 * n] = Minv @ (u - D @ z[n : 2 * n])
            if tau > 0:
                dz[2 * n :] = (z[n : 2 * n] - z[2 * n :]) / tau
            return dz

        z, h = z0.copy(), T / steps
        for _ in range(steps):
            k1 = f(z)
            k2 = f(z + 0.5 * h * k1)
            k3 = f(z + 0.5 * h * k2)
            k4 = f(z + h * k3)
            z = z + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        columns.append(z)
    return np.array(columns).T


@pytest.mark.parametrize("tau", [0.0, 0.005])
@pytest.mark.parametrize("stiffness", [30.0, 3e4])
def test_spectral_radius_against_integration(tau, stiffness):
    # The paper arm's size: M ~ diag(1.8, 0.2), D1 = diag(60, 12). RK4 with
    # 4000 steps per 1 ms period: local error (h |lambda|)^5, h |lambda| <=
    # 0.05 here, far below the 1e-8 tolerance on the spectral radius.
    M = np.array([[1.8, 0.3], [0.3, 0.2]])
    D, D1 = np.diag([0.75, 0.058]), np.diag([60.0, 12.0])
    K = stiffness * np.eye(2)
    T = 1e-3
    dut = held_loop_spectral_radius(
        M=M, D=D, D1=D1, stiffness=K, sample_period=T, filter_time_constant=tau
    )
    reference = np.max(
        np.abs(np.linalg.eigvals(one_period_by_integration(M, D, D1, K, T, tau)))
    )
    assert dut == pytest.approx(reference, abs=1e-8)


def test_held_position_feedback_on_a_double_integrator():
    # Unit mass, no damping, u = -K q(t_k) held for T: q(T) = q + v T - K q T^2/2,
    # v(T) = v - K q T, so the map has trace 2 - K T^2 and determinant
    # 1 + K T^2 / 2; with complex eigenvalues rho = sqrt(1 + K T^2 / 2) > 1.
    for K in (0.5, 1.0, 3.0):
        rho = held_loop_spectral_radius(
            M=np.eye(1),
            D=np.zeros((1, 1)),
            D1=np.zeros((1, 1)),
            stiffness=np.array([[K]]),
            sample_period=1.0,
        )
        assert rho == pytest.approx(np.sqrt(1.0 + K / 2.0), rel=1e-13)
