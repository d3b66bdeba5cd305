"""Does the method scale to a robot that measures its world in metres?

The paper's gains were chosen for a 2-link arm whose free space F spans about
1 to 2 rad in joint space and whose inertia is about 1.5 kg m^2. This study
derives how every gain must change when lengths and inertia change, checks
the rule by simulating a scenario and its scaled copy, and measures the time
to converge of the mobile base (models/mobile_base.yaml) against the start's
distance from phi(r(0)), with the paper's gains unchanged and with the gains
that the rule gives for the base.

The rule. Scale every length in q by L (q = L q~: the wall, the obstacles,
the path, the start), the inertia by mu (M = mu M0) and, optionally, time by
tau (t = tau t~). The closed loop (1), (19), (28), (33), (35) then has the
solution q(t) = L q~(t / tau), r(t) = r~(t / tau), g(t) = sigma g~(t / tau),
with sigma = mu L^2 / tau^2, exactly, when

    lambda  = lambda0 L^(2 (kappa - l))      l obstacle functions (wall included)
    k       = sigma k0
    D + D1  = (mu / tau) (D0 + D1_0)         D: the model's joint damping
    D2      = (mu / tau) D2_0
    gamma4  = sigma gamma4_0
    gamma2  = gamma2_0 sigma^(1 - gamma3)
    gamma1  = gamma1_0 / tau
    v_d     = (L / tau) v_d0
    kappa, gamma3, r(0) unchanged.

Derivation. s = ||qbar||^2 -> L^2 s and every O_i -> L^2 O_i, so with the
lambda above s^kappa + Psi -> L^(2 kappa) (s^kappa + Psi) and U(q) = U0(q~):
U is homogeneous of degree 0. Then W = k U = sigma W0 and dW/dqbar = (sigma
/ L) dW0/dqbar~. The error system (20), M qbar'' + (C + D + D1) qbar' +
dW/dqbar = 0, becomes mu L / tau^2 times M0 qbar~'' + (D0 + D1_0) qbar~' +
dW0/dqbar~ = 0 under the rule. In (28) both terms scale as sigma / tau (the
first through D2, the second through dW/dphi = (sigma / L) dW0/dphi~ and
phi' = L phi~'), so g = sigma g0 with g(0) = W(0). In (33), beta(W) needs
gamma4 = sigma gamma4_0, the factor (k - g) / ((k - g) + gamma2 W^gamma3)
needs gamma2 sigma^gamma3 = sigma gamma2_0, 1 - exp(-gamma1 t) needs gamma1 t
unchanged, and v(r) = v_d / ||phi_x'(r)|| must be v0(r) / tau.

Mapping the paper's arm onto the base: the worlds are not similar (the arm
has l = 3 obstacle functions, the base 4, and the arm's O_i are in task
metres while its s is in rad^2), so L, mu and lambda are measured:

    L       = sqrt(area of F in q, base / area of F in q, arm)
    mu      = M_00 of the base / M_00 of the arm (averaged along its path)
    lambda  = lambda0 L^(2 kappa) P0 / P, with log P the mean of
              sum_i log O_i(f(phi(r))) over the path

The last choice makes Psi(phi)^(1/kappa) along the base's path L^2 times the
arm's: the navigation function has the same Hessian at the path (2 sigma k0
Psi^(-1/kappa)) and turns flat at the same distance, in units of L. For
similar worlds it is the rule's lambda exactly. Every axis of the base takes
the arm's joint-1 gains (D1 = 60, D2 = 30, d1 = 0.75); D1 is then (mu / tau)
(0.75 + 60) - 5 for the base's damping of 5 N s/m.

Example:
    python -m diagrams.scaling_study --output out/scaling_study
"""

import argparse
import math
import multiprocessing
import sys
import tempfile
import time
import xml.etree.ElementTree as ET
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from diagrams.atomic_files import write_json_atomically
from diagrams.monte_carlo import converged_after
from diagrams.run_scenario import (
    ScenarioSimulation,
    SimulationError,
    prepare_output_folder,
)
from diagrams.scenario import Scenario, ScenarioError, load_scenario
from diagrams.validation import check_arm
from models import MODELS_DIR
from systems.navigation_function import clearances, obstacle_functions

REFERENCE_SCENARIO = MODELS_DIR / "paper_experiment.yaml"
"""The paper's Section 5 scenario: the arm the paper's gains were tuned for."""

STUDY_SCENARIO = MODELS_DIR / "mobile_base.yaml"
"""The robot that measures its world in metres."""

CONVERGED_ERROR = 1e-3
"""[m] "converged": ||q - phi(r)|| below this until the end of the run."""

DEFAULT_DISTANCES = tuple(float(d) for d in np.linspace(0.25, 3.5, 10))
"""[m] start distances ||q(0) - phi(r(0))|| of the study, up to across the arena."""

GAIN_SETS = ("paper", "rule")
"""The study's gain sets: the paper's unchanged, and the rule's for the base."""


@dataclass(frozen=True)
class Gains:
    """A controller's gains, the same on every joint, and the damping they act with.

    Attributes:
        kappa, lambda_, k, D1, D2, gamma1, gamma2, gamma3, gamma4: the
            scenario's ``controller`` keys (D1 and D2 one diagonal entry,
            used for every joint).
        damping: the model's joint damping D that D1 adds to [N s/m for a
            prismatic joint, N m s/rad for a revolute one].
    """

    kappa: int
    lambda_: float
    k: float
    D1: float
    D2: float
    gamma1: float
    gamma2: float
    gamma3: float
    gamma4: float
    damping: float


PAPER_GAINS = Gains(
    kappa=8,
    lambda_=256.0,
    k=10.0,
    D1=60.0,
    D2=30.0,
    gamma1=1.0,
    gamma2=10.0,
    gamma3=0.8,
    gamma4=5.0,
    damping=0.75,
)
"""Section 5's gains for joint 1 of the paper's arm (d1 = 0.75 kg m^2/s)."""


def _check_scales(length_scale, inertia_scale, time_scale) -> None:
    for name, value in (
        ("length_scale", length_scale),
        ("inertia_scale", inertia_scale),
        ("time_scale", time_scale),
    ):
        try:
            good = math.isfinite(value) and value > 0
        except TypeError:
            good = False
        if not good:
            raise ValueError(f"{name} must be a finite number > 0, got {value!r}")


def energy_scale(length_scale: float, inertia_scale: float, time_scale: float = 1.0):
    """sigma = mu L^2 / tau^2, the factor on k, W = k U, g and gamma4."""
    _check_scales(length_scale, inertia_scale, time_scale)
    return inertia_scale * length_scale**2 / time_scale**2


def similar_world_lambda_scale(
    length_scale: float, *, kappa: int, obstacle_functions: int
) -> float:
    """L^(2 (kappa - l)): lambda's factor that keeps U(L q~) = U0(q~) exactly.

    Args:
        length_scale: L.
        kappa: the navigation function's exponent.
        obstacle_functions: l, the wall and the obstacles together.
    """
    _check_scales(length_scale, 1.0, 1.0)
    return float(length_scale) ** (2 * (int(kappa) - int(obstacle_functions)))


def gains_for(
    length_scale: float,
    inertia_scale: float,
    *,
    damping: float,
    lambda_scale: float,
    time_scale: float = 1.0,
    reference: Gains = PAPER_GAINS,
) -> Gains:
    """The reference gains carried over to lengths L, inertia mu and time tau.

    Args:
        length_scale: L, new lengths over the reference's.
        inertia_scale: mu, new inertia over the reference's.
        damping: the new model's joint damping D (D1 = (mu / tau) (D0 + D1_0)
            - D, so that D + D1 follows the rule whatever D is; D1 < 0 when
            D is larger, and the controller then cancels part of D).
        lambda_scale: lambda / lambda0: similar_world_lambda_scale() for a
            world that is the reference's scaled, mapping_scales()'s
            "lambda_scale" for another one.
        time_scale: tau, new times over the reference's.
        reference: the gains to carry over (default: the paper's).

    Returns:
        The new Gains (their `damping` is `damping`).

    Raises:
        ValueError: a scale is not a finite number > 0, or the reference
            breaks D + D1 > D2 > 0 (then so would the result).
    """
    sigma = energy_scale(length_scale, inertia_scale, time_scale)
    if not (math.isfinite(lambda_scale) and lambda_scale > 0):
        raise ValueError(
            f"lambda_scale must be a finite number > 0, got {lambda_scale}"
        )
    r = reference
    if not r.damping + r.D1 > r.D2 > 0.0:
        raise ValueError(
            f"the reference gains break D + D1 > D2 > 0: D = {r.damping}, "
            f"D1 = {r.D1}, D2 = {r.D2}"
        )
    rate = inertia_scale / time_scale  # the factor on every damping
    gains = Gains(
        kappa=r.kappa,
        lambda_=r.lambda_ * lambda_scale,
        k=sigma * r.k,
        D1=rate * (r.damping + r.D1) - damping,
        D2=rate * r.D2,
        gamma1=r.gamma1 / time_scale,
        gamma2=r.gamma2 * sigma ** (1.0 - r.gamma3),
        gamma3=r.gamma3,
        gamma4=sigma * r.gamma4,
        damping=float(damping),
    )
    return gains


def with_gains(scenario: Scenario, gains: Gains) -> Scenario:
    """A copy of `scenario` whose controller uses `gains` on every joint."""
    result = scenario.copy()
    c = result.controller
    joints = len(c.D1)
    c.kappa = int(gains.kappa)
    c.lambda_ = float(gains.lambda_)
    c.k = float(gains.k)
    c.D1 = [float(gains.D1)] * joints
    c.D2 = [float(gains.D2)] * joints
    c.gamma1 = float(gains.gamma1)
    c.gamma2 = float(gains.gamma2)
    c.gamma3 = float(gains.gamma3)
    c.gamma4 = float(gains.gamma4)
    return result


def _scaled_points(points, factor: float):
    return None if points is None else [[factor * x for x in p] for p in points]


def scaled_scenario(
    scenario: Scenario,
    *,
    length_scale: float,
    inertia_scale: float,
    time_scale: float = 1.0,
) -> Scenario:
    """The scenario in other units: lengths times L, inertia times mu, time tau.

    Geometry (wall, obstacles, path, start, joint guess, path.epsilon) is
    multiplied by L, the speed by L / tau, the duration and the simulator's
    largest step by tau, and the gains follow the rule of the module
    docstring; D1 is multiplied by mu / tau, which is the rule when the
    model's joint damping is mu / tau times the old one (as in
    scaled_urdf()). The model file is not changed: point ``arm.urdf`` at a
    model whose mass matrix is mu times the old one (scaled_urdf()).

    Args:
        scenario: a scenario whose generalized coordinates are lengths
            (prismatic joints, like the mobile base).
        length_scale: L.
        inertia_scale: mu.
        time_scale: tau.

    Returns:
        A new Scenario; `scenario` is not changed.

    Raises:
        ValueError: a scale is not a finite number > 0, or the scenario is a
            two-link arm (``initial.elbow``), whose angles no length scales.
    """
    _check_scales(length_scale, inertia_scale, time_scale)
    if scenario.initial.elbow is not None:
        raise ValueError(
            "initial.elbow: a two-link arm's joint angles cannot be scaled by a "
            "length; the rule needs prismatic coordinates"
        )
    L, tau = float(length_scale), float(time_scale)
    sigma = energy_scale(L, inertia_scale, tau)
    rate = inertia_scale / tau
    result = scenario.copy()
    w = result.workspace
    for circle in [w.boundary, *w.obstacles]:
        circle.center = [L * x for x in circle.center]
        circle.radius = L * circle.radius
    p = result.path
    if p.circle is not None:
        p.circle.center = [L * x for x in p.circle.center]
        p.circle.radius = L * p.circle.radius
    p.waypoints = _scaled_points(p.waypoints, L)
    p.joint_waypoints = _scaled_points(p.joint_waypoints, L)
    p.speed = L / tau * p.speed
    p.epsilon = L * p.epsilon
    i = result.initial
    i.end_effector = [L * x for x in i.end_effector]
    if i.joint_guess is not None:
        i.joint_guess = [L * x for x in i.joint_guess]
    c = result.controller
    c.lambda_ = c.lambda_ * similar_world_lambda_scale(
        L, kappa=c.kappa, obstacle_functions=1 + len(w.obstacles)
    )
    c.k = sigma * c.k
    c.D1 = [rate * x for x in c.D1]
    c.D2 = [rate * x for x in c.D2]
    c.gamma1 = c.gamma1 / tau
    c.gamma2 = c.gamma2 * sigma ** (1.0 - c.gamma3)
    c.gamma4 = sigma * c.gamma4
    m = result.implementation
    m.filter_time_constant = tau * m.filter_time_constant
    m.sample_period = tau * m.sample_period
    m.coulomb_friction = [inertia_scale * L / tau**2 * x for x in m.coulomb_friction]
    m.friction_smoothing_velocity = L / tau * m.friction_smoothing_velocity
    s = result.simulation
    s.duration = tau * s.duration
    s.simulator_config.max_step_size = tau * s.simulator_config.max_step_size
    return result


def _scale_attribute(element, name: str, factor: float) -> None:
    text = element.get(name)
    if text is not None:
        element.set(name, " ".join(repr(factor * float(x)) for x in text.split()))


def scaled_urdf(
    text: str,
    *,
    length_scale: float,
    inertia_scale: float,
    time_scale: float = 1.0,
) -> str:
    """A URDF of prismatic joints with lengths times L, masses times mu.

    Every origin, frame offset, geometry size and joint limit is multiplied
    by L, every mass by mu, every body's rotational inertia by mu L^2, the
    joints' damping by mu / tau, their friction and effort limits by mu L /
    tau^2 and their velocity limits by L / tau. The mass matrix of the model
    is then exactly mu times the old one, and f(L q) = L f0(q).

    Args:
        text: the URDF.
        length_scale, inertia_scale, time_scale: L, mu, tau.

    Returns:
        The scaled URDF text.

    Raises:
        ValueError: a scale is not a finite number > 0, the text is not XML,
            or a joint is not prismatic or fixed (an angle has no length).
    """
    _check_scales(length_scale, inertia_scale, time_scale)
    L, mu, tau = float(length_scale), float(inertia_scale), float(time_scale)
    try:
        root = ET.fromstring(text)
    except ET.ParseError as error:
        raise ValueError(f"the URDF is not valid XML: {error}") from None
    for joint in root.iter("joint"):
        kind = joint.get("type")
        if joint.find("parent") is not None and kind not in ("prismatic", "fixed"):
            raise ValueError(
                f"joint {joint.get('name')!r} is {kind}: only prismatic and fixed "
                "joints can be scaled by a length"
            )
        for dynamics in joint.iter("dynamics"):
            _scale_attribute(dynamics, "damping", mu / tau)
            _scale_attribute(dynamics, "friction", mu * L / tau**2)
        for limit in joint.iter("limit"):
            _scale_attribute(limit, "lower", L)
            _scale_attribute(limit, "upper", L)
            _scale_attribute(limit, "velocity", L / tau)
            _scale_attribute(limit, "effort", mu * L / tau**2)
    for element in root.iter():
        if element.tag == "origin" or element.tag.endswith("frame"):
            _scale_attribute(element, "xyz", L)
    for mass in root.iter("mass"):
        _scale_attribute(mass, "value", mu)
    for inertia in root.iter("inertia"):
        for name in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"):
            _scale_attribute(inertia, name, mu * L**2)
    for box in root.iter("box"):
        _scale_attribute(box, "size", L)
    for shape in [*root.iter("cylinder"), *root.iter("sphere"), *root.iter("capsule")]:
        _scale_attribute(shape, "radius", L)
        _scale_attribute(shape, "length", L)
    for mesh in root.iter("mesh"):
        mesh.set("scale", mesh.get("scale", "1 1 1"))
        _scale_attribute(mesh, "scale", L)
    return ET.tostring(root, encoding="unicode")


def _urdf_file(urdf: str) -> Path:
    """The file a scenario's ``arm.urdf`` names (``package://`` resolved)."""
    if "://" not in urdf:
        return Path(urdf)
    from pydrake.multibody.parsing import PackageMap

    packages = PackageMap()
    packages.AddPackageXml(str(MODELS_DIR / "package.xml"))
    return Path(packages.ResolveUrl(urdf))


def scaled_model_scenario(
    scenario: Scenario,
    folder,
    *,
    length_scale: float,
    inertia_scale: float,
    time_scale: float = 1.0,
) -> Scenario:
    """scaled_scenario() with its model scaled too, written to `folder`.

    Returns:
        The scaled Scenario, its ``arm.urdf`` the scaled model file.
    """
    scales = dict(
        length_scale=length_scale, inertia_scale=inertia_scale, time_scale=time_scale
    )
    result = scaled_scenario(scenario, **scales)
    source = _urdf_file(scenario.arm.urdf)
    target = Path(folder) / f"scaled_{source.name}"
    target.write_text(scaled_urdf(source.read_text(), **scales))
    result.arm.urdf = str(target)
    return result


# Measurements for carrying the paper's gains to another robot.


def configuration_space_area(scenario: Scenario, *, grid: int = 100) -> float:
    """The area of F in joint coordinates, for a planar model with two joints.

    A grid of `grid` x `grid` cells over the wall's bounding box in task
    space; each cell centre p in F adds the cell's area divided by |det J| at
    q = f^-1(p) (the closed form on ``initial.elbow``'s branch, or Newton from
    ``initial.joint_guess``).

    Raises:
        ValueError: the model is not planar with two joints, or grid < 2.
    """
    if grid < 2:
        raise ValueError(f"grid must be at least 2, got {grid}")
    model = check_arm(scenario)
    world = scenario.workspace.sphere_world()
    if world.boundary_center.size != 2 or model.kinematics.num_positions != 2:
        raise ValueError(
            "configuration_space_area needs a planar model with two joints, got "
            f"{model.kinematics.num_positions} joints in "
            f"{world.boundary_center.size} dimensions"
        )
    h = 2.0 * world.boundary_radius / grid
    axis = -world.boundary_radius + h * (np.arange(grid) + 0.5)
    x, y = np.meshgrid(axis + world.boundary_center[0], axis + world.boundary_center[1])
    points = np.column_stack([x.ravel(), y.ravel()])
    points = points[np.all(clearances(points, world) > 0.0, axis=1)]
    if model.two_link is not None:
        determinants = [
            np.linalg.det(model.two_link.jacobian(model.two_link.inverse(p)))
            for p in points
        ]
    else:
        guess = np.asarray(scenario.initial.joint_guess, dtype=float)
        determinants = [
            np.linalg.det(model.kinematics.jacobian(model.kinematics.inverse(p, guess)))
            for p in points
        ]
    return float(h * h * np.sum(1.0 / np.abs(determinants)))


def _path_samples(model, samples: int) -> np.ndarray:
    period = model.path.period or 2.0 * np.pi
    return np.linspace(0.0, period, samples, endpoint=False)


def mean_joint_inertia(scenario: Scenario, *, joint: int = 0, samples: int = 72):
    """M[joint, joint] averaged over phi(r) along one lap of the path."""
    model = check_arm(scenario)
    plant = model.plant
    context = plant.CreateDefaultContext()
    values = []
    for r in _path_samples(model, samples):
        plant.SetPositions(context, model.path.phi(float(r)))
        values.append(plant.CalcMassMatrix(context)[joint, joint])
    return float(np.mean(values))


def mean_log_obstacle_product(scenario: Scenario, *, samples: int = 720) -> float:
    """The mean over one lap of log prod_i O_i(f(phi(r))), i.e. log(Psi / lambda)."""
    model = check_arm(scenario)
    world = scenario.workspace.sphere_world()
    total = 0.0
    for r in _path_samples(model, samples):
        values, _ = obstacle_functions(
            model.kinematics.forward(model.path.phi(float(r))), world
        )
        total += float(np.sum(np.log(values)))
    return total / samples


def path_length(scenario: Scenario, *, samples: int = 2000) -> float:
    """The length of phi over one lap, in joint coordinates."""
    model = check_arm(scenario)
    r = np.append(_path_samples(model, samples), model.path.period or 2.0 * np.pi)
    phi = np.array([model.path.phi(float(x)) for x in r])
    return float(np.sum(np.linalg.norm(np.diff(phi, axis=0), axis=1)))


def mapping_scales(reference: Scenario, scenario: Scenario, *, grid: int = 100):
    """L, mu and lambda's factor that carry `reference`'s gains to `scenario`.

    L = sqrt(ratio of the areas of F in joint coordinates), mu = ratio of
    M_00 averaged along each path, and lambda / lambda0 = L^(2 kappa) P0 / P
    (the module docstring); for a scaled copy of `reference` these are its
    L, mu and L^(2 (kappa - l)).

    Returns:
        {"length_scale", "inertia_scale", "lambda_scale", "measured": {...}}
        with the measured areas, inertias, mean log products and, as a
        cross-check of L, the path lengths in joint coordinates.
    """
    kappa = reference.controller.kappa
    area = [configuration_space_area(s, grid=grid) for s in (reference, scenario)]
    inertia = [mean_joint_inertia(s) for s in (reference, scenario)]
    log_product = [mean_log_obstacle_product(s) for s in (reference, scenario)]
    length = [path_length(s) for s in (reference, scenario)]
    L = math.sqrt(area[1] / area[0])
    return {
        "length_scale": L,
        "inertia_scale": inertia[1] / inertia[0],
        "lambda_scale": math.exp(
            2 * kappa * math.log(L) + log_product[0] - log_product[1]
        ),
        "measured": {
            "configuration_space_area": area,
            "mean_inertia_M00": inertia,
            "mean_log_obstacle_product": log_product,
            "path_length": length,
            "path_length_ratio": length[1] / length[0],
            "grid": grid,
        },
    }


def model_damping(scenario: Scenario) -> np.ndarray:
    """The diagonal of the model's joint damping D."""
    from systems.path_tracking_controller import joint_damping

    return np.diag(joint_damping(check_arm(scenario).plant)).copy()


def rule_gains(reference: Scenario, scenario: Scenario, *, grid: int = 100) -> dict:
    """The rule's gains for `scenario`'s robot, carried over from `reference`.

    Every joint of `scenario` takes the paper's joint-1 gains (PAPER_GAINS),
    with mapping_scales() and time_scale 1.

    Returns:
        {"gains": Gains, "scales": mapping_scales()'s dict}.

    Raises:
        ValueError: the model's joints do not all have the same damping.
    """
    scales = mapping_scales(reference, scenario, grid=grid)
    damping = model_damping(scenario)
    if not np.all(damping == damping[0]):
        raise ValueError(
            f"the model's joints have different damping {damping.tolist()}; "
            "rule_gains gives every joint the same gains"
        )
    gains = gains_for(
        scales["length_scale"],
        scales["inertia_scale"],
        damping=float(damping[0]),
        lambda_scale=scales["lambda_scale"],
    )
    return {"gains": gains, "scales": scales}


# The study.


def starts_at_distances(
    scenario: Scenario, distances, *, r0: float, margin: float = 0.1
) -> list[list[float]]:
    """A start in F at each distance from f(phi(r0)), as far from the circles as can be.

    For each distance d, the point of the circle of radius d around
    f(phi(r0)) (720 directions) whose least clearance to the wall and the
    obstacles is largest; for the mobile base (f the identity) d is
    ||q(0) - phi(r0)||.

    Raises:
        ValueError: no point at some distance keeps `margin` from every circle.
    """
    model = check_arm(scenario)
    world = scenario.workspace.sphere_world()
    target = model.kinematics.forward(model.path.phi(float(r0)))
    angles = np.linspace(0.0, 2.0 * np.pi, 720, endpoint=False)
    directions = np.column_stack([np.cos(angles), np.sin(angles)])
    starts = []
    for d in distances:
        candidates = target + d * directions
        least = clearances(candidates, world).min(axis=1)
        best = int(np.argmax(least))
        if not least[best] >= margin:
            raise ValueError(
                f"no start at distance {d} m from phi(r0) keeps {margin} m from "
                "the wall and the obstacles"
            )
        starts.append([float(x) for x in candidates[best]])
    return starts


CURVE_STEP = 0.25
"""[s] the time step of the tracking-error curves kept in scaling_study.json."""


def _run_record(result, threshold: float) -> dict:
    tr, summary = result.trajectory, result.summary
    error = tr.tracking_error
    converge = None if summary["collided"] else converged_after(tr.t, error, threshold)
    curve_t = np.arange(0.0, tr.t[-1] + 1e-9, CURVE_STEP)
    clearance = summary["min_clearance"]
    return {
        "distance": float(error[0]),
        "time_to_converge": converge,
        "final_tracking_error": summary["final_tracking_error"],
        "collided": summary["collided"],
        "min_clearance": min([clearance["boundary"], *clearance["obstacles"]]),
        "min_clearance_detail": clearance,
        "max_abs_torque": summary["max_abs_torque"],
        "initial_navigation_value": float(tr.W[0]),
        "duration": summary["duration"],
        "wall_time_s": summary["wall_time_s"],
        "error_curve": {
            "t": curve_t.tolist(),
            "error": np.interp(curve_t, tr.t, error).tolist(),
        },
    }


# A pool worker's setup and simulations (Drake leaks memory when diagrams
# are built in a loop: each worker builds one per gain set).
_worker_setup = None
_worker_simulations = {}


def _init_worker(setup: dict) -> None:
    global _worker_setup
    _worker_setup = setup


def _simulate_start(setup: dict, simulations: dict, task: tuple) -> dict:
    """One study run: gain set `name` from `start`, on a kept simulation."""
    index, name, start = task
    if name not in simulations:
        simulations[name] = ScenarioSimulation(setup["scenarios"][name])
    result = simulations[name].run(end_effector=start, r0=setup["r0"])
    return {"index": index, "name": name, **_run_record(result, setup["threshold"])}


def _pool_task(task: tuple) -> dict:
    return _simulate_start(_worker_setup, _worker_simulations, task)


def _simulate_all(setup: dict, tasks: list, workers: int) -> list:
    if workers == 1:
        simulations = {}
        return [_simulate_start(setup, simulations, task) for task in tasks]
    context = multiprocessing.get_context("spawn")
    with context.Pool(workers, initializer=_init_worker, initargs=(setup,)) as pool:
        return list(pool.imap_unordered(_pool_task, tasks))


def _hermite(t, x, v, at) -> np.ndarray:
    """Cubic Hermite interpolation of samples x(t) with slopes v at times `at`."""
    j = np.clip(np.searchsorted(t, at, side="right") - 1, 0, len(t) - 2)
    h = t[j + 1] - t[j]
    u = ((at - t[j]) / h)[:, np.newaxis]
    h = h[:, np.newaxis]
    return (
        (1 + 2 * u) * (1 - u) ** 2 * x[j]
        + u * (1 - u) ** 2 * h * v[j]
        + u * u * (3 - 2 * u) * x[j + 1]
        + u * u * (u - 1) * h * v[j + 1]
    )


def similarity_check(
    scenario: Scenario,
    *,
    length_scale: float,
    inertia_scale: float,
    time_scale: float = 1.0,
    duration: float = 2.0,
) -> dict:
    """Simulates `scenario` and its scaled copy (model included) and compares.

    The scaled run's q(tau t) / L, r(tau t) and g(tau t) / sigma are taken by
    cubic Hermite interpolation (q with qdot, r with rdot; g linearly) at the
    reference run's logged times t and compared with q0(t), r0(t), g0(t).

    Returns:
        {"max_error_q" [m of the reference], "relative_error_q" (over the
        largest ||q0(t) - q0(0)||), "max_error_r", "relative_error_g" (over
        max |g0|), "steps" of both runs, the scales and "duration"}, plus
        "curves" for the figure: t, q0, q / L, and the error per time.
    """
    reference = scenario.copy()
    reference.simulation.duration = duration
    sigma = energy_scale(length_scale, inertia_scale, time_scale)
    with tempfile.TemporaryDirectory() as folder:
        scaled = scaled_model_scenario(
            reference,
            folder,
            length_scale=length_scale,
            inertia_scale=inertia_scale,
            time_scale=time_scale,
        )
        runs = [ScenarioSimulation(s).run() for s in (reference, scaled)]
    a, b = (run.trajectory for run in runs)
    at = time_scale * a.t
    q = _hermite(b.t, b.q, b.v, at) / length_scale
    r = _hermite(b.t, b.r[:, np.newaxis], b.rdot[:, np.newaxis] * 1.0, at)[:, 0]
    g = np.interp(at, b.t, b.g) / sigma
    error_q = np.linalg.norm(q - a.q, axis=1)
    extent = float(np.max(np.linalg.norm(a.q - a.q[0], axis=1)))
    return {
        "length_scale": length_scale,
        "inertia_scale": inertia_scale,
        "time_scale": time_scale,
        "duration": duration,
        "max_error_q": float(error_q.max()),
        "relative_error_q": float(error_q.max() / extent),
        "motion_extent": extent,
        "max_error_r": float(np.max(np.abs(r - a.r))),
        "relative_error_g": float(np.max(np.abs(g - a.g)) / np.max(np.abs(a.g))),
        "steps": [int(a.t.size), int(b.t.size)],
        "curves": {
            "t": a.t.tolist(),
            "q_reference": a.q.tolist(),
            "q_scaled_over_L": q.tolist(),
            "error_q": error_q.tolist(),
        },
    }


def _apply_simulator_overrides(scenario: Scenario, accuracy, max_step) -> Scenario:
    result = scenario.copy()
    config = result.simulation.simulator_config
    if accuracy is not None:
        config.accuracy = float(accuracy)
    if max_step is not None:
        config.max_step_size = float(max_step)
    return result


def run(
    *,
    scenario: Scenario,
    output_dir,
    reference: Scenario | None = None,
    distances=DEFAULT_DISTANCES,
    r0: float = 0.0,
    duration: float = 40.0,
    threshold: float = CONVERGED_ERROR,
    workers: int = 2,
    grid: int = 100,
    similarity_scales: tuple[float, float, float] = (2.0, 3.0, 1.0),
    similarity_duration: float = 5.0,
    accuracy: float | None = None,
    max_step: float | None = None,
) -> dict:
    """The scaling study; writes scaling_study.json and its two figures.

    Args:
        scenario: the robot to study (the mobile base); its start and r0 are
            used by the similarity check, its model and world by the study.
        output_dir: the folder for scaling_study.json,
            scaling_time_to_converge.png and scaling_similarity.png.
        reference: the scenario the paper's gains were tuned for (default:
            models/paper_experiment.yaml).
        distances: start distances from phi(r0) [m] (starts_at_distances).
        r0: the fixed r(0) of every study run.
        duration: simulated time of each study run [s].
        threshold: "converged" below this ||q - phi(r)|| [m].
        workers: processes (1: in this process).
        grid: cells per side of configuration_space_area's grid.
        similarity_scales: (L, mu, tau) of the similarity check.
        similarity_duration: its simulated time [s] (of the unscaled run).
        accuracy, max_step: override the simulator's accuracy and largest step
            [s] in every run (None: the scenario's).

    Returns:
        The data written to scaling_study.json.

    Raises:
        ValueError: a bad argument, named; SimulationError from a run.
    """
    if not duration > 0:
        raise ValueError(f"duration must be > 0, got {duration}")
    if not threshold > 0:
        raise ValueError(f"threshold must be > 0, got {threshold}")
    if not similarity_duration > 0:
        raise ValueError(f"similarity_duration must be > 0, got {similarity_duration}")
    if int(workers) < 1:
        raise ValueError(f"workers must be at least 1, got {workers}")
    distances = [float(d) for d in distances]
    if not distances or min(distances) <= 0:
        raise ValueError(f"distances must be > 0 and not empty, got {distances}")
    start_time = time.perf_counter()
    output_dir = Path(output_dir)
    if reference is None:
        reference = load_scenario(REFERENCE_SCENARIO, check_navigation_function=False)
    scenario = _apply_simulator_overrides(scenario, accuracy, max_step)
    rule = rule_gains(reference, scenario, grid=grid)
    gain_sets = {"paper": PAPER_GAINS, "rule": rule["gains"]}
    scenarios = {}
    for name, gains in gain_sets.items():
        variant = with_gains(scenario, gains)
        variant.simulation.duration = duration
        scenarios[name] = variant
    starts = starts_at_distances(scenario, distances, r0=r0)
    setup = {"scenarios": scenarios, "r0": float(r0), "threshold": threshold}
    tasks = [(i, name, s) for i, s in enumerate(starts) for name in GAIN_SETS]
    records = _simulate_all(setup, tasks, int(workers))
    entries = [
        {"start": s, "requested_distance": d}
        for s, d in zip(starts, distances, strict=True)
    ]
    for record in sorted(records, key=lambda x: (x["index"], x["name"])):
        entries[record.pop("index")][record.pop("name")] = record
    L, mu, tau = similarity_scales
    similarity = similarity_check(
        scenario,
        length_scale=L,
        inertia_scale=mu,
        time_scale=tau,
        duration=similarity_duration,
    )
    result = {
        "r0": float(r0),
        "duration": duration,
        "threshold": threshold,
        "mapping": rule["scales"],
        "gain_sets": {name: asdict(g) for name, g in gain_sets.items()},
        "starts": entries,
        "similarity": similarity,
        "wall_time_s": time.perf_counter() - start_time,
    }
    output_dir.mkdir(parents=True, exist_ok=True)
    write_json_atomically(result, output_dir / "scaling_study.json")
    from diagrams.figures import save_figure

    save_figure(figure_time_to_converge(result, scenario), output_dir / FIGURE_NAMES[0])
    save_figure(figure_similarity(result, scenario), output_dir / FIGURE_NAMES[1])
    return result


FIGURE_NAMES = ("scaling_time_to_converge.png", "scaling_similarity.png")

_STYLES = {
    "paper": {"color": "tab:red", "marker": "s", "label": "paper's gains unchanged"},
    "rule": {"color": "tab:blue", "marker": "o", "label": "gains by the rule"},
}


def figure_time_to_converge(result: dict, scenario: Scenario):
    """The starts, time to converge against start distance, the tracking errors."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(18, 4.6), layout="constrained")
    starts, ax, *curves = fig.subplots(1, 4)
    duration, threshold = result["duration"], result["threshold"]
    distances = [e["rule"]["distance"] for e in result["starts"]]
    colors = _distance_colors(distances)
    _draw_starts(starts, result, scenario, colors)
    for offset, name in enumerate(GAIN_SETS):
        style = _STYLES[name]
        d = [e[name]["distance"] for e in result["starts"]]
        t = [e[name]["time_to_converge"] for e in result["starts"]]
        if any(y is not None for y in t):
            ax.plot(
                [x for x, y in zip(d, t, strict=True) if y is not None],
                [y for y in t if y is not None],
                color=style["color"],
                marker=style["marker"],
                label=style["label"],
            )
        stalled = [x for x, y in zip(d, t, strict=True) if y is None]
        if stalled:
            ax.plot(
                stalled,
                [duration * (1.0 + 0.03 * offset)] * len(stalled),
                linestyle="none",
                marker="x",
                markersize=9,
                color=style["color"],
                label=f"{style['label']}: not within {duration:g} s",
            )
    ax.axhline(duration, color="0.6", linewidth=0.8, linestyle=":")
    ax.set_xlabel("start distance ||q(0) - phi(r(0))|| [m]")
    ax.set_ylabel(f"time to converge to {threshold:g} m [s]")
    ax.set_ylim(0.0, 1.08 * duration)
    ax.set_title(f"mobile base, r(0) = {result['r0']:g}")
    ax.legend(fontsize=8, loc="lower right")
    ax.grid(alpha=0.3)
    for axis, name in zip(curves, GAIN_SETS, strict=True):
        for entry, color in zip(result["starts"], colors, strict=True):
            curve = entry[name]["error_curve"]
            axis.semilogy(
                curve["t"],
                np.maximum(curve["error"], 1e-12),
                color=color,
                label=f"{entry[name]['distance']:.2f} m",
            )
        axis.axhline(threshold, color="0.4", linewidth=0.8, linestyle="--")
        axis.set_xlabel("t [s]")
        axis.set_ylabel("||q - phi(r)|| [m]")
        axis.set_title(_STYLES[name]["label"])
        axis.grid(alpha=0.3, which="both")
    curves[1].legend(fontsize=7, title="start distance", loc="lower left", ncol=2)
    return fig


def _draw_starts(ax, result: dict, scenario: Scenario, colors) -> None:
    """F, the path, phi(r(0)) and the starts coloured by their distance."""
    from diagrams.figures import draw_workspace, set_workspace_limits

    world = scenario.workspace.sphere_world()
    model = check_arm(scenario)
    r = _path_samples(model, 361)
    path = np.array([model.kinematics.forward(model.path.phi(float(x))) for x in r])
    draw_workspace(ax, world, np.vstack([path, path[:1]]))
    target = model.kinematics.forward(model.path.phi(result["r0"]))
    ax.plot(*target, marker="*", markersize=14, color="k", label="phi(r(0))")
    for entry, color in zip(result["starts"], colors, strict=True):
        ax.plot(*entry["start"], marker="o", color=color, markeredgecolor="k")
    set_workspace_limits(ax, world)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title("starts (coloured by distance)")
    ax.legend(fontsize=8, loc="upper left")


def _distance_colors(distances):
    from matplotlib import colormaps

    span = max(distances) - min(distances) or 1.0
    cmap = colormaps["viridis"]
    return [cmap(0.9 * (d - min(distances)) / span) for d in distances]


def figure_similarity(result: dict, scenario: Scenario):
    """The similarity check: q0(t) and q(tau t) / L in F, and their difference."""
    from matplotlib.figure import Figure

    from diagrams.figures import draw_workspace, set_workspace_limits

    s = result["similarity"]
    curves = s["curves"]
    fig = Figure(figsize=(11, 4.6), layout="constrained")
    ax, err = fig.subplots(1, 2)
    draw_workspace(ax, scenario.workspace.sphere_world())
    q0, q1 = np.array(curves["q_reference"]), np.array(curves["q_scaled_over_L"])
    ax.plot(q0[:, 0], q0[:, 1], color="tab:blue", linewidth=3, label="q0(t)")
    ax.plot(
        q1[:, 0],
        q1[:, 1],
        color="tab:orange",
        linestyle="--",
        label=f"q(tau t) / L, L = {s['length_scale']:g}, mu = {s['inertia_scale']:g}",
    )
    set_workspace_limits(ax, scenario.workspace.sphere_world())
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend(fontsize=8, loc="upper left")
    err.semilogy(curves["t"], np.maximum(curves["error_q"], 1e-17), color="tab:blue")
    err.set_xlabel("t [s]")
    err.set_ylabel("||q(tau t) / L - q0(t)|| [m]")
    err.set_title(
        f"max {s['max_error_q']:.2g} m, {s['relative_error_q']:.2g} of the motion "
        f"(tau = {s['time_scale']:g})"
    )
    err.grid(alpha=0.3, which="both")
    return fig


def format_table(result: dict) -> str:
    """The study's table: start distance and time to converge per gain set."""
    header = "converge [s] / final error [m]"
    lines = [
        f"{'distance [m]':>12}   {'paper: ' + header:>38}   {'rule: ' + header:>38}"
    ]
    for entry in result["starts"]:
        cells = []
        for name in GAIN_SETS:
            e = entry[name]
            t = e["time_to_converge"]
            shown = f"{t:.2f}" if t is not None else f"> {result['duration']:g}"
            cells.append(f"{shown:>10} / {e['final_tracking_error']:.2e}")
        lines.append(
            f"{entry['rule']['distance']:12.3f}   {cells[0]:>30}   {cells[1]:>30}"
        )
    s = result["similarity"]
    lines.append(
        f"similarity (L = {s['length_scale']:g}, mu = {s['inertia_scale']:g}, "
        f"tau = {s['time_scale']:g}, {s['duration']:g} s): max |q/L - q0| = "
        f"{s['max_error_q']:.3g} m ({s['relative_error_q']:.3g} of the motion)"
    )
    return "\n".join(lines)


def _positive(text: str) -> float:
    value = float(text)
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text}")
    return value


def _positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got {text}")
    return value


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--scenario",
        default=str(STUDY_SCENARIO),
        help="the robot to study (default: models/mobile_base.yaml)",
    )
    parser.add_argument(
        "--reference",
        default=str(REFERENCE_SCENARIO),
        help="the scenario the paper's gains were tuned for "
        "(default: models/paper_experiment.yaml)",
    )
    parser.add_argument(
        "--output", default="out/scaling_study", help="folder for the results"
    )
    parser.add_argument(
        "--starts", type=_positive_int, default=10, help="number of start distances"
    )
    parser.add_argument(
        "--min-distance",
        type=_positive,
        default=DEFAULT_DISTANCES[0],
        help="smallest start distance from phi(r0) [m]",
    )
    parser.add_argument(
        "--max-distance",
        type=_positive,
        default=DEFAULT_DISTANCES[-1],
        help="largest start distance from phi(r0) [m]",
    )
    parser.add_argument(
        "--r0", type=float, default=0.0, help="r(0) of every study run (fixed)"
    )
    parser.add_argument(
        "--duration", type=_positive, default=40.0, help="simulated time per run [s]"
    )
    parser.add_argument(
        "--threshold",
        type=_positive,
        default=CONVERGED_ERROR,
        help="converged when ||q - phi(r)|| stays below this [m]",
    )
    parser.add_argument(
        "--workers", type=_positive_int, default=2, help="processes for the runs"
    )
    parser.add_argument(
        "--grid",
        type=_positive_int,
        default=100,
        help="cells per side of the grid that measures the area of F",
    )
    parser.add_argument(
        "--similarity-length-scale",
        type=_positive,
        default=2.0,
        help="L of the similarity check",
    )
    parser.add_argument(
        "--similarity-inertia-scale",
        type=_positive,
        default=3.0,
        help="mu of the similarity check",
    )
    parser.add_argument(
        "--similarity-time-scale",
        type=_positive,
        default=1.0,
        help="tau of the similarity check",
    )
    parser.add_argument(
        "--similarity-duration",
        type=_positive,
        default=5.0,
        help="simulated time of the similarity check's unscaled run [s]",
    )
    parser.add_argument(
        "--accuracy",
        type=_positive,
        default=None,
        help="override the integrator's accuracy in every run",
    )
    parser.add_argument(
        "--max-step",
        type=_positive,
        default=None,
        help="override the integrator's largest step in every run [s]",
    )
    args = parser.parse_args(argv)
    try:
        if args.max_distance < args.min_distance:
            raise ScenarioError(
                f"--max-distance: must be >= --min-distance = {args.min_distance}, "
                f"got {args.max_distance}"
            )
        scenario = load_scenario(args.scenario, check_navigation_function=False)
        reference = load_scenario(args.reference, check_navigation_function=False)
        output_dir = prepare_output_folder(args.output)
    except ScenarioError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    try:
        result = run(
            scenario=scenario,
            output_dir=output_dir,
            reference=reference,
            distances=np.linspace(args.min_distance, args.max_distance, args.starts),
            r0=args.r0,
            duration=args.duration,
            threshold=args.threshold,
            workers=args.workers,
            grid=args.grid,
            similarity_scales=(
                args.similarity_length_scale,
                args.similarity_inertia_scale,
                args.similarity_time_scale,
            ),
            similarity_duration=args.similarity_duration,
            accuracy=args.accuracy,
            max_step=args.max_step,
        )
    except (ValueError, SimulationError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    print(format_table(result))
    written = ["scaling_study.json", *FIGURE_NAMES]
    print("wrote " + ", ".join(str(output_dir / name) for name in written))
    return 0


if __name__ == "__main__":
    sys.exit(main())
