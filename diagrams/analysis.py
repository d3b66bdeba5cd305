"""Local stability of the closed loop with Drake's analysis tools.

1. Section 3.1: with the path frozen at a point (v = 0, the point-to-point
   controller (12) with the navigation function), ``Linearize`` the closed loop
   at q = q_d, qdot = 0 and report its eigenvalues, for k = 1, 10, 100
   (Corollary 1: the local rate grows with k).
2. Theorem 2: the local exponential convergence rate of the error system
   (20) along the path, measured from the slope of log ||q - phi(r)|| in a
   20 s run, against the rate the linearised error system predicts (its
   Floquet exponents over one lap of the converged periodic motion).

Example:
    python -m diagrams.analysis --scenario models/paper_experiment.yaml \
        --output out/analysis
"""

import argparse
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake.systems.framework import (
    Context,
    InputPortSelection,
    OutputPortSelection,
    System,
)
from pydrake.systems.primitives import Linearize, LinearSystem

from diagrams.atomic_files import write_json_atomically
from diagrams.path_tracking import (
    PathTrackingHandles,
    make_path_tracking_diagram,
    set_initial_conditions,
)
from diagrams.run_scenario import simulate
from diagrams.scenario import Scenario, ScenarioError, load_scenario
from diagrams.validation import factor_product_evaluator
from systems.cbf_qp_controller import CBF_QP, NO_AUTODIFF
from systems.navigation_function import ShapeWorld, obstacle_functions
from systems.path_tracking_controller import joint_damping


class DiscreteStateError(ValueError):
    """Linearize was asked to handle a system with discrete or abstract state."""


def require_differentiable_law(scenario: Scenario) -> None:
    """Raises ScenarioError for the cbf_qp law, which has no AutoDiffXd form."""
    if scenario.controller.law == CBF_QP:
        raise ScenarioError(f"controller.law: cannot be analysed: {NO_AUTODIFF}")


def make_analysis_diagram(
    scenario: Scenario, *, velocity_filter: bool = False
) -> tuple:
    """The scenario's closed loop for analysis: continuous and convertible.

    No zero-order hold and no visualiser; the velocity filter only when asked
    (it is continuous). Every system converts to AutoDiffXd, so
    ``diagram.ToAutoDiffXd()`` and ``Linearize`` work.

    Returns:
        (diagram, handles) as make_path_tracking_diagram.

    Raises:
        ScenarioError: the law is cbf_qp (require_differentiable_law).
    """
    require_differentiable_law(scenario)
    scenario = scenario.copy()
    scenario.implementation.sample_period = 0.0
    if not velocity_filter:
        scenario.implementation.filter_time_constant = 0.0
    return make_path_tracking_diagram(scenario)


def require_continuous(system: System, context: Context) -> None:
    """Raises DiscreteStateError if `system` has discrete or abstract state.

    Drake's Linearize aborts the whole process (an uncatchable C++ assertion)
    on discrete state; this check turns that into a Python exception.
    """
    discrete = context.num_discrete_state_groups()
    abstract = context.num_abstract_states()
    if discrete or abstract:
        raise DiscreteStateError(
            f"{system.get_name() or 'the system'} has {discrete} discrete and "
            f"{abstract} abstract state groups (a ZeroOrderHold or a discrete "
            "plant); Linearize needs a continuous system: build it with "
            "make_analysis_diagram()"
        )


def linearize(system: System, context: Context) -> LinearSystem:
    """Linearize(system, context) for an input-free, continuous system.

    Raises:
        DiscreteStateError: the system has discrete or abstract state.
    """
    require_continuous(system, context)
    return Linearize(
        system,
        context,
        input_port_index=InputPortSelection.kNoInput,
        output_port_index=OutputPortSelection.kNoOutput,
    )


def state_indices(diagram, context: Context, handles: PathTrackingHandles) -> dict:
    """Indices of q, v, g, r in the diagram's continuous state vector."""
    probe = context.Clone()
    plant, controller = handles.plant, handles.controller
    n = plant.num_positions()
    markers = np.arange(1.0, 2 * n + 3)
    plant.SetPositionsAndVelocities(
        plant.GetMyMutableContextFromRoot(probe), markers[: 2 * n]
    )
    controller.GetMyMutableContextFromRoot(probe).SetContinuousState(markers[2 * n :])
    x = probe.get_continuous_state_vector().CopyToVector()
    where = {value: i for i, value in enumerate(x) if value in markers}
    index = [where[m] for m in markers]
    return {
        "q": index[:n],
        "v": index[n : 2 * n],
        "g": index[2 * n],
        "r": index[2 * n + 1],
    }


@dataclass
class FrozenPathLinearization:
    """The closed loop linearised at q = q_d = phi(r), qdot = 0, v = 0.

    Attributes:
        k: the potential gain.
        r: the path parameter of the frozen target.
        q_d: the target phi(r).
        A: the state matrix over the diagram's continuous state.
        eigenvalues: all eigenvalues of A.
        qv_eigenvalues: eigenvalues of its (q, qdot) block.
        gr_eigenvalues: eigenvalues of its (g, r) block.
        rate: -max Re of the (q, qdot) eigenvalues [1/s].
        predicted_eigenvalues: eigenvalues of the closed form
            [[0, I], [-M^-1 k H, -M^-1 (D + D1)]], H = 2 Psi(q_d)^(-1/kappa) I
            the Hessian of U at the target.
    """

    k: float
    r: float
    q_d: np.ndarray
    A: np.ndarray
    eigenvalues: np.ndarray
    qv_eigenvalues: np.ndarray
    gr_eigenvalues: np.ndarray
    rate: float
    predicted_eigenvalues: np.ndarray


def linearize_frozen_path(
    scenario: Scenario, *, k: float | None = None, r: float | None = None
) -> FrozenPathLinearization:
    """Linearizes the point-to-point closed loop (v = 0) at its target.

    Args:
        scenario: the scenario (its hold and filter are dropped).
        k: the potential gain, default the scenario's.
        r: the frozen path parameter, default the scenario's initial r0
            (pi/3 for the paper scenario; "nearest" is resolved at q(0)).
    """
    frozen = scenario.copy()
    frozen.controller.law = "proposed"  # the navigation function (26)
    frozen.path.speed = 0.0
    if k is not None:
        frozen.controller.k = float(k)
        frozen.controller.gamma4 = min(frozen.controller.gamma4, 0.5 * float(k))
    diagram, handles = make_analysis_diagram(frozen)
    context = diagram.CreateDefaultContext()
    if r is None:
        if frozen.initial.r0 == "nearest":
            from diagrams.path_tracking import initial_configuration

            r = initial_configuration(frozen, handles)[1]
        else:
            r = float(frozen.initial.r0)
    q_d = handles.path.phi(r)
    set_initial_conditions(diagram, handles, context, q_d, r)
    A = linearize(diagram, context).A()
    index = state_indices(diagram, context, handles)
    qv = index["q"] + index["v"]
    gr = [index["g"], index["r"]]
    qv_eigenvalues = np.linalg.eigvals(A[np.ix_(qv, qv)])
    predicted = _predicted_eigenvalues(frozen, handles, q_d)
    return FrozenPathLinearization(
        k=frozen.controller.k,
        r=float(r),
        q_d=q_d,
        A=A,
        eigenvalues=_sorted(np.linalg.eigvals(A)),
        qv_eigenvalues=_sorted(qv_eigenvalues),
        gr_eigenvalues=_sorted(np.linalg.eigvals(A[np.ix_(gr, gr)])),
        rate=float(-np.max(qv_eigenvalues.real)),
        predicted_eigenvalues=_sorted(predicted),
    )


def _sorted(values: np.ndarray) -> np.ndarray:
    return values[np.lexsort((values.imag, values.real))]


def _psi_function(scenario: Scenario, handles: PathTrackingHandles):
    """q -> Psi(q) = lambda prod O_i(f(q)); for a ShapeWorld the product of
    every factor (the pairs' and the joint limits')."""
    lam = scenario.controller.lambda_
    if isinstance(handles.world, ShapeWorld):
        log_product = factor_product_evaluator(scenario, handles.plant)
        return lambda q: lam * math.exp(log_product(q))

    def psi(q):
        values, _ = obstacle_functions(handles.kinematics.forward(q), handles.world)
        return lam * float(np.prod(values))

    return psi


def _mass_and_coriolis(plant, context, q, qdot):
    """M(q) and the matrix C(qdot, q) (columns by the polarization identity)."""
    plant.SetPositions(context, q)
    M = plant.CalcMassMatrix(context)
    n = q.size
    C = np.zeros((n, n))
    for j in range(n):
        e = np.zeros(n)
        e[j] = 1.0
        plant.SetVelocities(context, qdot + e)
        plus = plant.CalcBiasTerm(context)
        plant.SetVelocities(context, qdot - e)
        C[:, j] = (plus - plant.CalcBiasTerm(context)) / 4.0
    return M, C


def _predicted_eigenvalues(scenario, handles, q_d) -> np.ndarray:
    plant = handles.plant
    context = plant.CreateDefaultContext()
    n = q_d.size
    M, _ = _mass_and_coriolis(plant, context, q_d, np.zeros(n))
    c = scenario.controller
    psi = _psi_function(scenario, handles)
    stiffness = c.k * 2.0 * psi(q_d) ** (-1.0 / c.kappa)
    damping = joint_damping(plant) + np.diag(c.D1)
    Minv = np.linalg.inv(M)
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-stiffness * Minv, -Minv @ damping]])
    return np.linalg.eigvals(A)


@dataclass
class ErrorSystemRates:
    """Floquet analysis of the linearised error system (20) along the path.

    Attributes:
        period: one lap at rdot = v(r) [s].
        multipliers: eigenvalues of the monodromy matrix over one lap.
        exponents: ln|multiplier| / period [1/s], for the multipliers above
            1e-12; faster modes decay by more than 1e-12 per lap and are not
            resolved by the eigenvalues of a double-precision matrix.
        rate: the slowest rate, -max(exponents) [1/s].
    """

    period: float
    multipliers: np.ndarray
    exponents: np.ndarray
    rate: float


def error_system_rates(scenario: Scenario, *, steps: int = 4000) -> ErrorSystemRates:
    """Floquet exponents of (20) linearised about qbar = 0 on the moving path.

    Along the converged motion q = phi(r(t)), rdot = v(r), (20) linearises to

        M(phi) qbar_ddot + (C(phi_dot, phi) + D + D1) qbar_dot + k H(phi) qbar = 0

    with H = 2 Psi(phi)^(-1/kappa) I the Hessian of U at qbar = 0. Its
    fundamental matrix over one lap (RK4, `steps` steps) is the monodromy
    matrix; the exponents ln|mu| / T are the local rates Theorem 2 is about.
    """
    if not scenario.path.speed > 0:
        raise ValueError("the error system along the path needs path.speed > 0")
    _, handles = make_analysis_diagram(scenario)
    path, plant = handles.path, handles.plant
    context = plant.CreateDefaultContext()
    c = scenario.controller
    damping = joint_damping(plant) + np.diag(c.D1)
    n = path.num_positions
    psi = _psi_function(scenario, handles)

    def rates(r):
        point = path.evaluate(r)
        return point, point.v

    # The lap time T = integral of dr / v(r) over one period, and r(t).
    grid = np.linspace(0.0, path.period, 2001)
    dt_dr = 1.0 / np.array([rates(r)[1] for r in grid])
    lap_times = np.concatenate(
        [[0.0], np.cumsum(0.5 * (dt_dr[1:] + dt_dr[:-1]) * np.diff(grid))]
    )
    period = float(lap_times[-1])

    def matrix(t):
        r = float(np.interp(t, lap_times, grid))
        point, v = rates(r)
        phi_dot = point.dphi * v
        M, C = _mass_and_coriolis(plant, context, point.phi, phi_dot)
        stiffness = c.k * 2.0 * psi(point.phi) ** (-1.0 / c.kappa)
        Minv = np.linalg.inv(M)
        return np.block(
            [[np.zeros((n, n)), np.eye(n)], [-stiffness * Minv, -Minv @ (C + damping)]]
        )

    h = period / steps
    Phi = np.eye(2 * n)
    t = 0.0
    for _ in range(steps):
        k1 = matrix(t) @ Phi
        A_mid = matrix(t + 0.5 * h)
        k2 = A_mid @ (Phi + 0.5 * h * k1)
        k3 = A_mid @ (Phi + 0.5 * h * k2)
        k4 = matrix(t + h) @ (Phi + h * k3)
        Phi = Phi + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        t += h
    multipliers = _sorted(np.linalg.eigvals(Phi))
    resolved = multipliers[np.abs(multipliers) > 1e-12]
    exponents = np.log(np.abs(resolved)) / period
    return ErrorSystemRates(
        period=period,
        multipliers=multipliers,
        exponents=np.sort(exponents),
        rate=float(-np.max(exponents)),
    )


def measured_rate(trajectory, t_start: float, t_end: float) -> float:
    """-slope of the least-squares line through log ||q - phi(r)|| on a window."""
    window = (trajectory.t >= t_start) & (trajectory.t <= t_end)
    log_error = np.log(np.maximum(trajectory.tracking_error[window], 1e-300))
    return float(-np.polyfit(trajectory.t[window], log_error, 1)[0])


def run(*, scenario: Scenario, output_dir: Path, window=(10.0, 20.0)) -> dict:
    """Runs every analysis and writes analysis.json; returns its content."""
    linearizations = [linearize_frozen_path(scenario, k=k) for k in (1.0, 10.0, 100.0)]
    floquet = error_system_rates(scenario)
    continuous = scenario.copy()
    continuous.implementation.sample_period = 0.0
    continuous.implementation.filter_time_constant = 0.0
    continuous.simulation.duration = max(scenario.simulation.duration, window[1])
    trajectory = simulate(scenario=continuous, controller="proposed").trajectory
    report = {
        "frozen_path": [
            {
                "k": lin.k,
                "r": lin.r,
                "q_d": lin.q_d.tolist(),
                "eigenvalues": _complex_list(lin.eigenvalues),
                "qv_eigenvalues": _complex_list(lin.qv_eigenvalues),
                "gr_eigenvalues": _complex_list(lin.gr_eigenvalues),
                "predicted_qv_eigenvalues": _complex_list(lin.predicted_eigenvalues),
                "hurwitz": bool(np.all(lin.qv_eigenvalues.real < 0)),
                "rate": lin.rate,
            }
            for lin in linearizations
        ],
        "error_system": {
            "period": floquet.period,
            "floquet_multipliers": _complex_list(floquet.multipliers),
            "floquet_exponents": floquet.exponents.tolist(),
            "predicted_rate": floquet.rate,
            "measured_rate": measured_rate(trajectory, *window),
            "measured_window": list(window),
        },
    }
    write_json_atomically(report, Path(output_dir) / "analysis.json")
    return report


def _complex_list(values) -> list:
    return [[float(np.real(z)), float(np.imag(z))] for z in values]


def format_report(report: dict) -> str:
    """The analysis results as a short text table."""
    lines = ["Frozen path (v = 0), linearised at q = q_d, qdot = 0:"]
    for item in report["frozen_path"]:
        qv = ", ".join(_format_complex(z) for z in item["qv_eigenvalues"])
        gr = ", ".join(_format_complex(z) for z in item["gr_eigenvalues"])
        lines.append(
            f"  k = {item['k']:>5g}: (q, qdot) eigenvalues {qv}; "
            f"(g, r): {gr}; rate {item['rate']:.4g} 1/s"
        )
    e = report["error_system"]
    lines.append(
        f"Error system (20) along the path: lap {e['period']:.4g} s, Floquet "
        f"exponents {', '.join(f'{x:.4g}' for x in e['floquet_exponents'])} 1/s"
    )
    lines.append(
        f"  predicted rate {e['predicted_rate']:.4g} 1/s, measured "
        f"{e['measured_rate']:.4g} 1/s (slope of log ||q - phi(r)|| over "
        f"{e['measured_window'][0]:g} to {e['measured_window'][1]:g} s)"
    )
    return "\n".join(lines)


def _format_complex(z) -> str:
    re, im = z
    return f"{re:.4g}" if abs(im) < 1e-9 else f"{re:.4g}{im:+.4g}j"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--scenario", required=True, help="scenario YAML file")
    parser.add_argument(
        "--output", default="out/analysis", help="folder for analysis.json"
    )
    args = parser.parse_args(argv)
    try:
        scenario = load_scenario(args.scenario)
        require_differentiable_law(scenario)
    except ScenarioError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    report = run(scenario=scenario, output_dir=Path(args.output))
    print(format_report(report))
    print(f"wrote {Path(args.output) / 'analysis.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
