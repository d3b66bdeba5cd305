"""Numerical limits: high-precision navigation function, non-finite states."""

import decimal
from decimal import Decimal

import numpy as np
import pytest

from diagrams.run_scenario import ScenarioSimulation, SimulationError
from systems.navigation_function import SphereWorld, navigation_value_and_gradients
from systems.reference_path import TwoLinkKinematics
from tests.conftest import load_continuous_paper_scenario

WORLD = SphereWorld.make([0.5, 0.0], 0.5, [[0.5, 0.0], [0.9, -0.08]], [0.09, 0.025])
ARM = TwoLinkKinematics(l1=0.5, l2=0.5, base=np.zeros(2), elbow=1)
LAM, K = 256.0, 10.0


def reference(qbar, p, J, kappa):
    """(26) and its gradients in 400-digit decimal arithmetic, from the inputs'
    exact binary values, with the gradient written directly as the derivative
    of s A^(-1/kappa) (not the rearranged form the implementation uses)."""
    with decimal.localcontext() as ctx:
        ctx.prec = 400  # the direct form cancels ~kappa * log10(s) digits
        D = Decimal
        qbar = [D(float(x)) for x in qbar]
        p = [D(float(x)) for x in p]
        J = [[D(float(x)) for x in row] for row in J]
        values, grads = [], []
        for i, (c, rho) in enumerate(zip(WORLD.centers, WORLD.radii, strict=True)):
            sign = D(-1) if i == 0 else D(1)
            off = [p[0] - D(float(c[0])), p[1] - D(float(c[1]))]
            values.append(sign * (off[0] ** 2 + off[1] ** 2 - D(float(rho)) ** 2))
            grads.append([2 * sign * off[0], 2 * sign * off[1]])
        psi = D(LAM)
        for v in values:
            psi *= v
        grad_psi = [D(0), D(0)]
        for i, g in enumerate(grads):
            others = D(LAM)
            for j, v in enumerate(values):
                if j != i:
                    others *= v
            grad_psi = [grad_psi[0] + others * g[0], grad_psi[1] + others * g[1]]
        s = qbar[0] ** 2 + qbar[1] ** 2
        a = s**kappa + psi
        root = (-(a.ln()) / kappa).exp()  # A^(-1/kappa)
        u = s * root
        jt_grad = [
            J[0][0] * grad_psi[0] + J[1][0] * grad_psi[1],
            J[0][1] * grad_psi[0] + J[1][1] * grad_psi[1],
        ]
        dA_dqbar = [
            kappa * s ** (kappa - 1) * 2 * qbar[i] + jt_grad[i] for i in range(2)
        ]
        dqbar = [
            2 * qbar[i] * root - s / kappa * root / a * dA_dqbar[i] for i in range(2)
        ]
        dphi = [-s / kappa * root / a * jt_grad[i] for i in range(2)]
        k = D(K)
        return (
            float(k * u),
            np.array([float(k * x) for x in dqbar]),
            np.array([float(k * x) for x in dphi]),
        )


def sample_points(rng, n):
    """End-effector points inside F: uniform, and within 1e-3 to 1e-12 m of a circle."""
    points = []
    while len(points) < n:
        p = rng.uniform([0.0, -0.5], [1.0, 0.5])
        if np.min(_clearance(p)) > 0 and abs(ARM.reach_cosine(p)) < 0.99:
            points.append(p)
    for center, radius, sign in zip(
        WORLD.centers, WORLD.radii, WORLD.signs, strict=True
    ):
        for depth in (1e-3, 1e-6, 1e-9, 1e-12):
            for angle in rng.uniform(0, 2 * np.pi, 3):
                # Inward: towards the wall's centre, away from an obstacle's.
                p = center + (radius + sign * depth) * np.array(
                    [np.cos(angle), np.sin(angle)]
                )
                if np.min(_clearance(p)) > 0 and abs(ARM.reach_cosine(p)) < 0.99:
                    points.append(p)
    return points


def _clearance(p):
    return WORLD.signs * (np.linalg.norm(p - WORLD.centers, axis=1) - WORLD.radii)


@pytest.mark.parametrize("kappa", [1, 2, 8, 20, 50, 100])
def test_navigation_function_against_high_precision(kappa):
    rng = np.random.default_rng(kappa)
    points = sample_points(rng, 40)
    near = [p for p in points if np.min(np.abs(_clearance(p))) < 2e-3]
    assert len(near) >= 20  # most of the 3 x 3 x 4 near-boundary points are reachable
    for p in points:
        q = ARM.inverse(p)
        J = ARM.jacobian(q)
        # Errors from 1e-3 rad to far from the target (||qbar|| up to ~7 rad).
        qbar = rng.normal(size=2)
        qbar *= 10 ** rng.uniform(-3, np.log10(7.0)) / np.linalg.norm(qbar)
        W, dqbar, dphi = navigation_value_and_gradients(
            qbar, p, J, WORLD, kappa=kappa, lam=LAM, k=K
        )
        W_ref, dqbar_ref, dphi_ref = reference(qbar, p, J, kappa)
        assert (
            np.isfinite(W) and np.all(np.isfinite(dqbar)) and np.all(np.isfinite(dphi))
        )
        # Relative error < 1e-9: of the value, and of each gradient relative
        # to its norm (a component can cancel to far below the others).
        tolerance = 1e-9
        assert abs(W - W_ref) <= tolerance * abs(W_ref)
        for got, want in ((dqbar, dqbar_ref), (dphi, dphi_ref)):
            scale = np.linalg.norm(want)
            if scale > 1e-300:  # representable
                assert np.linalg.norm(got - want) <= tolerance * scale, (
                    p,
                    qbar,
                    got,
                    want,
                )


@pytest.fixture(scope="module")
def simulation():
    scenario = load_continuous_paper_scenario()
    return ScenarioSimulation(scenario)


def test_nan_injected_at_start_stops_the_run(simulation):
    simulation.prepare()
    context = simulation.simulator.get_mutable_context()
    controller = simulation.handles.controller
    controller_context = controller.GetMyMutableContextFromRoot(context)
    controller_context.SetContinuousState([np.nan, 1.0])
    with pytest.raises(
        SimulationError, match=r"t = 0 s: .*controller state g = \[nan\]"
    ):
        simulation.advance(0.1)


def test_nan_injected_mid_run_stops_the_run_at_once(simulation):
    simulation.prepare()
    simulation.advance(0.05)
    context = simulation.simulator.get_mutable_context()
    plant = simulation.handles.plant
    # Written into the state vector directly: plant.SetVelocities refuses it.
    state = plant.GetMyMutableContextFromRoot(
        context
    ).get_mutable_continuous_state_vector()
    state.SetAtIndex(2, np.inf)
    with pytest.raises(SimulationError) as raised:
        simulation.advance(0.1)
    message = str(raised.value)
    assert "plant velocities v = [inf, " in message
    assert "t = 0.05 s" in message
    # The simulation can be reused after a failure.
    result = simulation.run(duration=0.01)
    assert result.summary["duration"] == pytest.approx(0.01)
