"""Checks a scenario before anything is simulated.

Every problem ends in one :class:`ScenarioError` whose message starts with
the YAML key path, e.g. ``workspace.obstacles[1].radius: must be > 0, got
-0.1``. Three layers:

1. :func:`check_structure`: the plain YAML data (read by Drake's safe
   ``yaml_load``) against the schema: unknown keys, wrong types, missing
   required keys, NaN or infinite numbers.
2. :func:`check_values`: the loaded scenario's values and geometry: radii,
   disjoint obstacles inside the wall, assumption (as2), gains.
3. :func:`check_arm`: the URDF and what the arm can reach.

:func:`find_spurious_minima` backs a warning when kappa looks too small for
(26) to be a navigation function.
"""

import dataclasses
import math
import types
import typing
from pathlib import Path

import numpy as np
from pydrake.systems.analysis import GetIntegrationSchemes

from diagrams import robot
from diagrams.robot import task_curve
from systems import float_kernel
from systems.cbf_qp_controller import CBF_QP, CONTROLLER_LAWS
from systems.chain_model import unsupported_reason
from systems.kinematics import IKError
from systems.navigation_function import (
    SphereWorld,
    clearances,
    factor_levels,
    navigation_value_and_gradients,
    navigation_values,
    obstacle_functions,
)
from systems.path_tracking_controller import joint_damping
from systems.reference_path import CirclePath, TwoLinkKinematics, minimize_over_r
from systems.shapes import MAX_EVALUATED_EXPONENT

MAX_SAMPLES = 1e8
"""The most zero-order-hold samples a run may take (a day of CPU at 1 us each)."""

SINGULAR_MARGIN = 0.01
"""|sin(theta_2)| below this counts as the singular (stretched or folded) arm."""


class ScenarioError(ValueError):
    """A scenario that cannot be simulated; the message names the YAML key."""


class NavigationFunctionWarning(UserWarning):
    """(26) has a minimum other than the target: kappa may be too small."""


class PlateauWarning(UserWarning):
    """kU(0) is within 1e-6 of k: the proposed law will wait, nearly still."""


class NumericalExitWarning(UserWarning):
    """The gains make a run likely to leave F through the implementation (torque
    saturation, the zero-order hold), although the continuous-time law cannot."""


def _fail(key: str, message: str):
    raise ScenarioError(f"{key}: {message}" if key else message)


def _describe(value) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _schema_fields(schema):
    if dataclasses.is_dataclass(schema):
        return {
            f.name: (f.type, f.metadata.get("required", False))
            for f in dataclasses.fields(schema)
        }
    return {f.name: (f.type, False) for f in schema.__fields__}


def _is_record(schema) -> bool:
    return dataclasses.is_dataclass(schema) or hasattr(schema, "__fields__")


def check_structure(data, schema, key: str = "") -> None:
    """Checks plain YAML data against a dataclass schema, naming the key.

    The conversions accepted are those of Drake's ``yaml_load_typed``: int to
    float, integral float to int, numeric strings to numbers.

    Raises:
        ScenarioError: unknown key, wrong type, missing required key, or a
            number that is NaN or infinite.
    """
    origin = typing.get_origin(schema)
    if _is_record(schema):
        if not isinstance(data, dict):
            _fail(key, f"must be a mapping, got {_describe(data)}")
        fields = _schema_fields(schema)
        for name in data:
            if name not in fields:
                _fail(
                    _join(key, name),
                    f"unknown key (expected one of: {', '.join(fields)})",
                )
        for name, (field_type, required) in fields.items():
            if name in data:
                check_structure(data[name], field_type, _join(key, name))
            elif required:
                _fail(_join(key, name), "missing required key")
    elif origin is list:
        (item_type,) = typing.get_args(schema)
        if not isinstance(data, list):
            _fail(key, f"must be a list, got {_describe(data)}")
        for i, item in enumerate(data):
            check_structure(item, item_type, f"{key}[{i}]")
    elif origin in (typing.Union, types.UnionType):
        options = [o for o in typing.get_args(schema) if o is not type(None)]
        if len(options) < len(typing.get_args(schema)):  # Optional: null is absent
            if data is None:
                return
            if len(options) == 1:
                check_structure(data, options[0], key)
                return
        for option in options:
            try:
                check_structure(data, option, key)
                return
            except ScenarioError:
                pass
        names = " or ".join(_type_name(option) for option in options)
        _fail(key, f"must be {names}, got {_describe(data)}")
    else:
        _check_scalar(data, schema, key)


def _join(key: str, name) -> str:
    if not (isinstance(name, str) and name.isidentifier()):
        name = repr(name)  # a stray key such as "\n" or 3 stays on one line
    return f"{key}.{name}" if key else name


def _type_name(schema) -> str:
    return {
        float: "a number",
        int: "an integer",
        str: "a string",
        bool: "true or false",
    }.get(schema, str(schema))


def _check_scalar(data, schema, key: str) -> None:
    if isinstance(data, (dict, list)) or data is None:
        _fail(key, f"must be {_type_name(schema)}, got {_describe(data)}")
    if schema is bool:
        if not isinstance(data, bool) and data not in ("true", "false"):
            _fail(key, f"must be true or false, got {_describe(data)}")
        return
    if schema is str:
        if not isinstance(data, str):
            _fail(key, f"must be a string, got {_describe(data)}")
        return
    if isinstance(data, bool):
        _fail(key, f"must be {_type_name(schema)}, got {_describe(data)}")
    if isinstance(data, str):
        try:
            data = schema(data)
        except ValueError:
            _fail(key, f"must be {_type_name(schema)}, got {_describe(data)}")
    if schema is int and isinstance(data, float):
        if not data.is_integer():
            _fail(key, f"must be an integer, got {data}")
    try:
        finite = math.isfinite(data)
    except OverflowError:  # an integer beyond the double range
        finite = False
    if not finite:
        _fail(key, f"must be a finite number, got {_describe(data)}")


def _check(condition, key: str, message: str) -> None:
    if not condition:
        _fail(key, message)


def _check_hardware(hardware) -> None:
    """``hardware``: the LCM client's keys (diagrams/lcm_controller.py)."""
    from diagrams.robot_drivers import DRIVERS

    _check(
        hardware.driver in DRIVERS,
        "hardware.driver",
        f"must be one of {', '.join(DRIVERS)}, got {hardware.driver!r}",
    )
    _check(
        0 <= hardware.ramp_in_time < math.inf,
        "hardware.ramp_in_time",
        f"must be >= 0 and finite, got {hardware.ramp_in_time}",
    )
    _check(
        0 < hardware.status_timeout < math.inf,
        "hardware.status_timeout",
        f"must be > 0 and finite, got {hardware.status_timeout}",
    )


def _check_point(value, key: str, size: int) -> None:
    _check(len(value) == size, key, f"must have {size} entries, got {len(value)}")


def check_values(scenario) -> None:
    """Checks the loaded scenario's values and the workspace geometry.

    Raises:
        ScenarioError: naming the first invalid key and why.
    """
    ws = scenario.workspace
    d = len(ws.boundary.center)
    _check(
        d in (2, 3),
        "workspace.boundary.center",
        f"must have 2 or 3 entries (the task-space dimension), got {d}",
    )
    if ws.spheres_only:
        _check_sphere_workspace(ws)
    else:
        _check_shape_workspace(ws, d)
    _check_collision_spheres(scenario)

    _check_path_config(scenario.path, d)
    if scenario.path.joint_waypoints is None:
        _check_path_clearance(scenario)

    init = scenario.initial
    _check(
        (init.end_effector is None) != (init.joints is None),
        "initial",
        "needs exactly one of end_effector (the start in task space) and joints "
        "(the start in joint space), got "
        + ("both" if init.joints is not None else "neither"),
    )
    if init.joints is not None:
        _check(
            init.elbow is None,
            "initial.elbow",
            "cannot accompany initial.joints, which gives q(0) itself",
        )
    else:
        _check_point(init.end_effector, "initial.end_effector", d)
        _check(
            (init.elbow is None) != (init.joint_guess is None),
            "initial",
            "needs exactly one of elbow (the closed-form branch of a two-joint "
            "planar arm) and joint_guess (Newton's start for any model), got "
            + ("both" if init.elbow is not None else "neither"),
        )
    _check(
        init.elbow in (None, "positive", "negative"),
        "initial.elbow",
        f"must be positive or negative, got {init.elbow!r}",
    )
    _check(
        not isinstance(init.r0, str) or init.r0 == "nearest",
        "initial.r0",
        f"must be a number or 'nearest', got {init.r0!r}",
    )
    if init.end_effector is not None:
        _check_start_in_free_space(
            np.asarray(init.end_effector, dtype=float), scenario, "initial.end_effector"
        )
    arm = scenario.arm
    _check(
        arm.joint_limit_margin >= 0,
        "arm.joint_limit_margin",
        f"must be >= 0 [rad or m], got {arm.joint_limit_margin}",
    )

    c = scenario.controller
    _check(
        c.law in CONTROLLER_LAWS,
        "controller.law",
        f"must be one of {', '.join(CONTROLLER_LAWS)}, got {c.law!r}",
    )
    _check(
        c.kappa >= 1, "controller.kappa", f"must be a positive integer, got {c.kappa}"
    )
    _check(c.lambda_ > 0, "controller.lambda", f"must be > 0, got {c.lambda_}")
    _check(
        c.potential_width is None or c.start_potential is None,
        "controller",
        "give at most one of potential_width and start_potential (each derives lambda)",
    )
    _check(
        c.influence_distance is None or c.influence_distance > 0,
        "controller.influence_distance",
        f"must be > 0 [m] or null (the paper's factors), got {c.influence_distance}",
    )
    _check(
        c.start_potential is None or 0 < c.start_potential < c.k,
        "controller.start_potential",
        f"must be in (0, k) = (0, {c.k}) (the target for kU(0)), got "
        f"{c.start_potential}",
    )
    _check(
        c.potential_width is None or c.potential_width > 0,
        "controller.potential_width",
        f"must be > 0 (a tracking error in the joints' units), got {c.potential_width}",
    )
    _check(c.k >= 1, "controller.k", f"must be >= 1 (Corollary 1), got {c.k}")
    _check(c.gamma1 > 0, "controller.gamma1", f"must be > 0, got {c.gamma1}")
    _check(c.gamma2 > 0, "controller.gamma2", f"must be > 0, got {c.gamma2}")
    _check(
        0.5 <= c.gamma3 < 1,
        "controller.gamma3",
        f"must be in [0.5, 1) (Theorem 1), got {c.gamma3}",
    )
    _check(
        0 < c.gamma4 < c.k,
        "controller.gamma4",
        f"must be in (0, k) = (0, {c.k}), got {c.gamma4}",
    )
    cbf = c.cbf
    _check(cbf.alpha > 0, "controller.cbf.alpha", f"must be > 0, got {cbf.alpha}")
    _check(
        cbf.torque_limit is None or cbf.torque_limit > 0,
        "controller.cbf.torque_limit",
        f"must be > 0 or null (no limit), got {cbf.torque_limit}",
    )

    impl = scenario.implementation
    _check(
        impl.filter_time_constant >= 0,
        "implementation.filter_time_constant",
        f"must be >= 0, got {impl.filter_time_constant}",
    )
    _check(
        impl.sample_period >= 0,
        "implementation.sample_period",
        f"must be >= 0, got {impl.sample_period}",
    )
    duration = scenario.simulation.duration
    if impl.sample_period > 0 and duration > 0:
        count = duration / impl.sample_period
        _check(
            count <= MAX_SAMPLES,
            "implementation.sample_period",
            f"{impl.sample_period:g} s gives {count:.3g} samples in "
            f"simulation.duration = {duration:g} s; at most {MAX_SAMPLES:.0e} are "
            "allowed",
        )
    _check(
        impl.chain_model in (True, False, "auto"),
        "implementation.chain_model",
        f"must be true, false or auto, got {_describe(impl.chain_model)}",
    )
    _check(
        all(x >= 0 for x in impl.coulomb_friction),
        "implementation.coulomb_friction",
        f"must be >= 0, got {impl.coulomb_friction}",
    )
    _check(
        impl.friction_smoothing_velocity > 0,
        "implementation.friction_smoothing_velocity",
        f"must be > 0, got {impl.friction_smoothing_velocity}",
    )
    _check(
        scenario.simulation.duration > 0,
        "simulation.duration",
        f"must be > 0, got {scenario.simulation.duration}",
    )
    _check_hardware(scenario.hardware)
    config = scenario.simulation.simulator_config
    schemes = GetIntegrationSchemes()
    _check(
        config.integration_scheme in schemes,
        "simulation.simulator_config.integration_scheme",
        f"must be one of {', '.join(schemes)}, got {config.integration_scheme!r}",
    )
    _check(
        0 < config.max_step_size < math.inf,
        "simulation.simulator_config.max_step_size",
        f"must be a finite number > 0 [s], got {config.max_step_size}",
    )
    _check(
        0 < config.accuracy < math.inf,
        "simulation.simulator_config.accuracy",
        f"must be a finite number > 0, got {config.accuracy}",
    )


def _check_joint_limits(scenario, plant, path, q0) -> None:
    """With arm.joint_limits: the model has limits, and q(0) and phi(r) (at
    PATH_SAMPLES points per lap) stay arm.joint_limit_margin inside each."""
    if not scenario.arm.joint_limits:
        return
    from systems.kinematics import model_joint_limits
    from systems.navigation_function import joint_limit_margins

    limits = model_joint_limits(plant)
    _check(
        bool(limits),
        "arm.joint_limits",
        "is true but no joint of the model has position limits",
    )
    margin = scenario.arm.joint_limit_margin

    def worst(q):
        margins = joint_limit_margins(q, limits)
        m = int(np.argmin(margins))
        limit = limits[m]
        side = (
            "lower"
            if q[limit.index] - limit.lower <= limit.upper - q[limit.index]
            else "upper"
        )
        return margins[m], limit, side

    least, limit, side = worst(q0)
    key = "initial.joints" if scenario.initial.joints is not None else "initial"
    _check(
        least >= margin,
        key,
        f"q(0) is {least:.6g} from joint {limit.name!r}'s {side} limit, less than "
        f"arm.joint_limit_margin = {margin}",
    )
    if path.period is not None:
        r = np.linspace(0.0, path.period, PATH_SAMPLES, endpoint=False)
    else:
        r = np.linspace(*path.curve.domain, PATH_SAMPLES)
    for s in r:
        least, limit, side = worst(path.phi(float(s)))
        _check(
            least >= margin,
            "path",
            f"the reference path phi(r) comes {least:.6g} from joint "
            f"{limit.name!r}'s {side} limit at r = {s:.4f}, less than "
            f"arm.joint_limit_margin = {margin}",
        )


def _check_posture_keys(scenario, nq: int, d: int) -> None:
    """path.rest_posture and path.posture_weights: only for a task-space path
    of a model with nq > d, nq entries each, the weights positive."""
    p = scenario.path
    for name in ("rest_posture", "posture_weights"):
        value = getattr(p, name)
        if value is None:
            continue
        key = f"path.{name}"
        _check(
            nq > d,
            key,
            f"is only for a model with more joints than task coordinates; this "
            f"one has {nq} joints for {d} coordinates, so the path fixes q",
        )
        _check(
            p.joint_waypoints is None,
            key,
            "is only for a task-space path (circle or waypoints); "
            "joint_waypoints give q itself",
        )
        _check_point(value, key, nq)
    if p.posture_weights is not None:
        worst = int(np.argmin(p.posture_weights))
        _check(
            p.posture_weights[worst] > 0,
            "path.posture_weights",
            f"must all be > 0, got {p.posture_weights[worst]} at joint {worst}",
        )
    redundant_task_path = nq > d and p.joint_waypoints is None
    if redundant_task_path and scenario.initial.end_effector is not None:
        _check(
            scenario.initial.joint_guess is not None,
            "initial.joint_guess",
            "is required with initial.end_effector when the model has more joints "
            "than task coordinates (Newton's start for the posture rule at x(0))",
        )


def _check_start_in_free_space(x0: np.ndarray, scenario, key: str) -> None:
    c0 = _end_effector_clearances(x0, scenario)
    worst = int(np.argmin(c0))
    _check(
        c0[worst] > 0,
        key,
        f"{x0.tolist()} is outside F: {-c0[worst]:.6g} m inside {_circle_name(worst)}",
    )


def _check_sphere_workspace(ws) -> None:
    """The paper's workspace: a circle (sphere) with disjoint circular holes."""
    _check(
        ws.boundary.radius is not None,
        "workspace.boundary",
        "needs exactly one of radius and semi_axes, got neither",
    )
    _check(
        ws.boundary.radius > 0,
        "workspace.boundary.radius",
        f"must be > 0, got {ws.boundary.radius}",
    )
    d = len(ws.boundary.center)
    wall_center = np.asarray(ws.boundary.center, dtype=float)
    for key, shape in [("workspace.boundary", ws.boundary)] + [
        (f"workspace.obstacles[{i}]", o) for i, o in enumerate(ws.obstacles)
    ]:
        for name in ("exponent", "rotation"):
            _check(
                getattr(shape, name) is None,
                f"{key}.{name}",
                "applies to semi_axes only (a radius gives a sphere)",
            )
    for i, obstacle in enumerate(ws.obstacles):
        key = f"workspace.obstacles[{i}]"
        _check_point(obstacle.center, f"{key}.center", d)
        _check(
            obstacle.radius is not None,
            key,
            "needs exactly one of radius and semi_axes, got neither",
        )
        _check(
            obstacle.radius > 0, f"{key}.radius", f"must be > 0, got {obstacle.radius}"
        )
        center = np.asarray(obstacle.center, dtype=float)
        reach = np.linalg.norm(center - wall_center) + obstacle.radius
        _check(
            reach < ws.boundary.radius,
            key,
            f"must lie strictly inside the boundary: it reaches {reach:.6g} m "
            f"from the boundary's centre, whose radius is {ws.boundary.radius}",
        )
        for j, other in enumerate(ws.obstacles[:i]):
            gap = (
                np.linalg.norm(center - np.asarray(other.center, dtype=float))
                - obstacle.radius
                - other.radius
            )
            _check(
                gap > 0,
                key,
                f"overlaps workspace.obstacles[{j}] (gap {gap:.6g} m); the "
                "paper's obstacles are disjoint",
            )


def _check_shape(shape, key: str, d: int):
    """One wall or obstacle given by radius or semi_axes; returns its
    systems.shapes shape."""
    _check_point(shape.center, f"{key}.center", d)
    given = [
        name for name in ("radius", "semi_axes") if getattr(shape, name) is not None
    ]
    _check(
        len(given) == 1,
        key,
        "needs exactly one of radius and semi_axes, got "
        + (" and ".join(given) if given else "neither"),
    )
    if shape.radius is not None:
        _check(shape.radius > 0, f"{key}.radius", f"must be > 0, got {shape.radius}")
        for name in ("exponent", "rotation"):
            _check(
                getattr(shape, name) is None,
                f"{key}.{name}",
                "applies to semi_axes only (a radius gives a sphere)",
            )
    else:
        _check(
            len(shape.semi_axes) == d,
            f"{key}.semi_axes",
            f"must have {d} entries (one per task coordinate), got "
            f"{len(shape.semi_axes)}",
        )
        _check(
            all(a > 0 for a in shape.semi_axes),
            f"{key}.semi_axes",
            f"must all be > 0, got {shape.semi_axes}",
        )
        p = 2 if shape.exponent is None else shape.exponent
        _check(
            p >= 2 and p % 2 == 0,
            f"{key}.exponent",
            f"must be an even integer >= 2, got {shape.exponent}",
        )
        _check(
            p <= MAX_EVALUATED_EXPONENT,
            f"{key}.exponent",
            f"must be at most {MAX_EVALUATED_EXPONENT} (beyond it a double cannot "
            f"evaluate the shape's function near it), got {shape.exponent}",
        )
        if shape.rotation is not None:
            size = 1 if d == 2 else 3
            what = "one angle [rad]" if d == 2 else "[roll, pitch, yaw] [rad]"
            _check(
                len(shape.rotation) == size,
                f"{key}.rotation",
                f"must be {what} in {d}-D, got {len(shape.rotation)} entries",
            )
    try:
        return shape.shape()
    except ValueError as error:
        _fail(key, str(error))


def _check_shape_workspace(ws, d: int) -> None:
    """Superellipsoids and spheres: each valid, the obstacles strictly inside
    the wall and pairwise disjoint, by exact distances between convex shapes
    (systems.shapes.containment_margin and separation)."""
    from systems.shapes import containment_margin, separation

    wall = _check_shape(ws.boundary, "workspace.boundary", d)
    shapes = []
    for i, obstacle in enumerate(ws.obstacles):
        key = f"workspace.obstacles[{i}]"
        shape = _check_shape(obstacle, key, d)
        margin = containment_margin(shape, wall)
        _check(
            margin > 0,
            key,
            "must lie strictly inside the boundary: "
            + (
                f"its least distance to the boundary is {margin:.6g} m"
                if margin > 0
                else f"it reaches the boundary or beyond (margin {margin:.6g} m)"
            ),
        )
        for j, other in enumerate(shapes):
            gap = separation(shape, other)
            _check(
                gap > 0,
                key,
                f"overlaps workspace.obstacles[{j}] (gap {gap:.6g} m); the "
                "obstacles must be disjoint",
            )
        shapes.append(shape)


def _check_collision_spheres(scenario) -> None:
    """``arm.collision_spheres``: offsets of 3 numbers, radii >= 0, and a
    sphere under the wall smaller than the wall."""
    ws = scenario.workspace
    wall = ws.boundary
    wall_size = wall.radius if wall.is_sphere else min(wall.semi_axes or [0.0])
    for j, sphere in enumerate(scenario.arm.collision_spheres):
        key = f"arm.collision_spheres[{j}]"
        _check(bool(sphere.frame), f"{key}.frame", "must name a frame of the model")
        _check_point(sphere.offset, f"{key}.offset", 3)
        _check(
            sphere.radius >= 0, f"{key}.radius", f"must be >= 0, got {sphere.radius}"
        )
        if sphere.inside_boundary:
            _check(
                sphere.radius < wall_size,
                f"{key}.radius",
                f"must be smaller than the boundary's "
                f"{'radius' if wall.is_sphere else 'least semi-axis'} "
                f"({wall_size}) for inside_boundary: true, got {sphere.radius}",
            )


def _end_effector_clearances(p, scenario) -> np.ndarray:
    """The end effector's Euclidean clearance at p to the wall and each
    obstacle (wall first), for spheres or shapes."""
    if scenario.workspace.spheres_only:
        return clearances(p, scenario.workspace.sphere_world())
    from systems.navigation_function import shape_clearances

    return shape_clearances(p, scenario.workspace.shape_world())


def _check_path_config(p, d: int) -> None:
    """The path's own keys: one kind, its geometry, direction, speed."""
    given = [
        name
        for name in ("circle", "waypoints", "joint_waypoints")
        if getattr(p, name) is not None
    ]
    _check(
        len(given) == 1,
        "path",
        "needs exactly one of circle, waypoints and joint_waypoints, got "
        + (" and ".join(given) if given else "none"),
    )
    if p.circle is not None:
        _check_point(p.circle.center, "path.circle.center", d)
        _check(
            p.circle.radius > 0,
            "path.circle.radius",
            f"must be > 0, got {p.circle.radius}",
        )
        normal = p.circle.normal
        if d == 2:
            _check(
                normal is None,
                "path.circle.normal",
                "is only for a 3-D circle; a 2-D circle lies in the task plane",
            )
        else:
            _check(
                normal is not None,
                "path.circle.normal",
                "is required for a 3-D circle (the axis the circle turns about)",
            )
            _check_point(normal, "path.circle.normal", 3)
            _check(
                np.linalg.norm(normal) > 0,
                "path.circle.normal",
                f"must not be zero, got {normal}",
            )
        _check(
            p.direction in (None, "counterclockwise", "clockwise"),
            "path.direction",
            f"must be counterclockwise or clockwise, got {p.direction!r}",
        )
    else:
        kind = given[0]
        _check(
            p.direction is None,
            "path.direction",
            f"cannot be given with path.{kind}: a spline is traversed in the "
            "order of its points",
        )
        points = getattr(p, kind)
        _check(
            len(points) >= 3,
            f"path.{kind}",
            f"needs at least 3 points for a closed spline, got {len(points)}",
        )
        if kind == "waypoints":
            for i, point in enumerate(points):
                _check_point(point, f"path.waypoints[{i}]", d)
        widths = {len(point) for point in points}
        _check(
            len(widths) == 1,
            f"path.{kind}",
            f"every point needs the same number of entries, got {sorted(widths)}",
        )
        for i, point in enumerate(points):
            following = points[(i + 1) % len(points)]
            _check(
                np.linalg.norm(np.subtract(following, point)) > 0,
                f"path.{kind}[{(i + 1) % len(points)}]",
                f"repeats the point before it, {point}: the spline needs distinct "
                "consecutive points (the last is followed by the first)",
            )
    _check(p.speed >= 0, "path.speed", f"must be >= 0, got {p.speed}")
    _check(
        p.speed_law in ("task", "joint"),
        "path.speed_law",
        f"must be task or joint, got {p.speed_law!r}",
    )
    _check(p.epsilon > 0, "path.epsilon", f"must be > 0, got {p.epsilon}")
    for name in ("lead_in_speed", "lead_in_acceleration"):
        value = getattr(p, name)
        _check(
            value is None or (math.isfinite(value) and value > 0),
            f"path.{name}",
            f"must be > 0 and finite, or null, got {value}",
        )
    for name in ("lead_in_clearance", "lead_in_planning_time"):
        value = getattr(p, name)
        _check(
            math.isfinite(value) and value > 0,
            f"path.{name}",
            f"must be > 0 and finite, got {value}",
        )


def _circle_name(index: int) -> str:
    return "the boundary" if index == 0 else f"workspace.obstacles[{index - 1}]"


PATH_SAMPLES = 3600
"""Points per lap at which a path is checked before local refinement."""


def _path_points(scenario, count: int = PATH_SAMPLES):
    """(r, phi_x(r)) on a grid over one lap of the task-space path."""
    curve = task_curve(scenario.path)
    start, end = curve.domain
    r = np.linspace(start, end, count, endpoint=curve.period is None)
    return r, np.array([curve.evaluate(float(ri))[0] for ri in r])


def _check_clearance_along(scenario, r, position_of, what: str) -> None:
    """Assumption (as2): the least clearance of position_of(r) over the grid
    `r`, refined near the closest point, is at least path.epsilon."""

    def least(s):
        return float(np.min(_end_effector_clearances(position_of(s), scenario)))

    if scenario.workspace.spheres_only:
        r_min, value = minimize_over_r(least, r)
    else:
        # Exact distances to superellipsoids cost far more one point at a
        # time: the grid is evaluated at once, then refined point by point.
        grid = np.array([position_of(float(s)) for s in r])
        values = np.min(_end_effector_clearances(grid, scenario), axis=1)
        r_min, value = minimize_over_r(least, r, values=values)
    x = position_of(r_min)
    j = int(np.argmin(_end_effector_clearances(x, scenario)))
    epsilon = scenario.path.epsilon
    _check(
        value >= epsilon,
        "path",
        f"{what} comes within {value:.6g} m of {_circle_name(j)} "
        f"at r = {r_min:.4f} (x = {x.round(4).tolist()}); assumption (as2) "
        f"needs at least path.epsilon = {epsilon} m",
    )


def _check_path_clearance(scenario) -> None:
    """Assumption (as2): phi_x stays at least epsilon inside F."""
    curve = task_curve(scenario.path)
    start, end = curve.domain
    r = np.linspace(start, end, PATH_SAMPLES, endpoint=curve.period is None)
    what = "the reference circle" if scenario.path.circle else "the reference path"
    _check_clearance_along(scenario, r, lambda s: curve.evaluate(float(s))[0], what)


def check_lead_in(scenario, model):
    """With ``path.lead_in``, the scenario's own start has a lead-in whose
    every factor of Psi keeps the planner's margin (diagrams/lead_in.py).

    Returns:
        The diagrams.lead_in.LeadIn, or None (no lead_in, or q(0) on the path).

    Raises:
        ScenarioError: naming path.lead_in and why there is none.
    """
    from diagrams.lead_in import NoLeadIn, make_lead_in

    if not scenario.path.lead_in:
        return None
    r0 = scenario.initial.r0
    try:
        return make_lead_in(
            scenario,
            model.plant,
            model.path,
            model.q0,
            None if r0 == "nearest" else float(r0),
        )
    except NoLeadIn as error:
        _fail("path.lead_in", f"from q(0): {error}")


def _first_line(error: Exception) -> str:
    text = str(error).strip()
    return text.splitlines()[0] if text else type(error).__name__


def chain_model_refusal(plant) -> str | None:
    """Why the compiled chain model cannot serve `plant`, or None."""
    reason = unsupported_reason(plant)
    if reason is not None:
        return f"the compiled chain model does not cover this model: {reason}"
    return None


def check_arm(scenario):
    """Loads the model file and checks it, the path and the start against it.

    Returns:
        The ScenarioRobot: plant, kinematics, closed form (or None), the
        reference path and q(0).

    Raises:
        ScenarioError: the URDF is missing, does not parse, is not fully
            actuated with one joint per task coordinate, lacks the end-effector
            frame; D1, D2 or another per-joint list has the wrong size or
            D + D1 > D2 > 0 fails; the path or the initial position is out of
            reach, near a singular configuration, or the inverse kinematics
            fails or does not close.
    """
    urdf = scenario.arm.urdf
    if "://" not in urdf and not Path(urdf).is_file():
        _fail("arm.urdf", f"no such file: {_describe(urdf)}")
    try:
        plant = robot.load_plant(urdf)
    except Exception as error:  # Drake's parser raises RuntimeError or worse
        _fail("arm.urdf", f"cannot be loaded: {_first_line(error)}")
    moving = [
        plant.get_joint(i)
        for i in plant.GetJointIndices()
        if plant.get_joint(i).num_velocities() > 0
    ]
    _check(
        plant.num_actuators() == len(moving),
        "arm.urdf",
        f"has {len(moving)} joint(s) but {plant.num_actuators()} actuated; "
        "every joint needs an actuator (<transmission>)",
    )
    nq, nv, nu = plant.num_positions(), plant.num_velocities(), plant.num_actuators()
    d = robot.task_dimension(scenario)
    _check(
        nq == nv == nu and nq >= d,
        "arm.urdf",
        f"the model has {nq} position(s), {nv} velocity(ies) and {nu} actuator(s), "
        f"but the task space has {d} coordinates (workspace.boundary.center): the "
        "task point must be able to follow the path, which needs at least one "
        "actuated revolute or prismatic joint per task coordinate",
    )
    frame = scenario.arm.end_effector_frame
    _check(
        plant.HasFrameNamed(frame),
        "arm.end_effector_frame",
        f"the URDF has no frame named {frame!r}",
    )

    if scenario.implementation.chain_model is True:
        reason = chain_model_refusal(plant)
        _check(
            reason is None,
            "implementation.chain_model",
            f"true, but {reason}; give auto (the chain where it covers the "
            "model, else the plant) or false",
        )

    c = scenario.controller
    for name in ("D1", "D2"):
        value = getattr(c, name)
        _check(
            len(value) == nv,
            f"controller.{name}",
            f"must have {nv} entries (one per joint), got {len(value)}",
        )
    friction = scenario.implementation.coulomb_friction
    _check(
        len(friction) in (0, nv),
        "implementation.coulomb_friction",
        f"must have {nv} entries (one per joint), or none, got {len(friction)}",
    )
    D = joint_damping(plant)
    D1, D2 = np.diag(c.D1), np.diag(c.D2)
    _check(
        np.min(np.linalg.eigvalsh(D2)) > 0,
        "controller.D2",
        f"must be positive definite (D2 > 0), got {c.D2}",
    )
    margin = np.min(np.linalg.eigvalsh(D + D1 - D2))
    _check(
        margin > 0,
        "controller.D1",
        f"D + D1 > D2 fails (smallest eigenvalue of D + D1 - D2 is {margin:.6g}); "
        f"D = {np.diag(D).tolist()} from the URDF's joint damping",
    )
    init = scenario.initial
    if init.joint_guess is not None:
        _check_point(init.joint_guess, "initial.joint_guess", nq)
    if init.joints is not None:
        _check_point(init.joints, "initial.joints", nq)
    if scenario.path.joint_waypoints is not None:
        for i, point in enumerate(scenario.path.joint_waypoints):
            _check_point(point, f"path.joint_waypoints[{i}]", nq)
    _check_posture_keys(scenario, nq, d)

    two_link = None
    if init.elbow is not None:
        try:
            two_link = robot.two_link_kinematics(scenario, plant)
        except ValueError as error:
            _fail(
                "initial.elbow",
                f"is only for a two-joint planar arm; use initial.joint_guess: {error}",
            )
        _check_reach(
            two_link,
            np.asarray(init.end_effector, dtype=float),
            "initial.end_effector",
        )
        if scenario.path.joint_waypoints is None:
            key = "path.circle" if scenario.path.circle else "path.waypoints"
            r, points = _path_points(scenario)
            for i, point in enumerate(points):
                _check_reach(two_link, point, key, f" (at r = {r[i]:.4f})")
        if robot.uses_closed_form(scenario):
            base_offset = np.linalg.norm(
                np.asarray(scenario.path.circle.center) - two_link.base
            )
            _check(
                base_offset > scenario.path.circle.radius,
                "path.circle",
                "must not enclose the arm's base: theta_1 would not return after a lap",
            )
    kinematics = robot.plant_kinematics(scenario, plant)
    try:
        path = robot.reference_path(scenario, kinematics, two_link)
    except IKError as error:
        _fail("path", str(error))
    except ValueError as error:
        _fail("path", str(error))
    try:
        q0 = robot.initial_joint_positions(scenario, kinematics, two_link)
    except ValueError as error:
        what = (
            "the posture rule"
            if robot.is_redundant(scenario, kinematics)
            else "the inverse kinematics"
        )
        _fail(
            "initial.end_effector",
            f"{what} from initial.joint_guess fails: {error}",
        )
    if init.joints is not None:
        _check_start_in_free_space(kinematics.forward(q0), scenario, "initial.joints")
    _check_joint_limits(scenario, plant, path, q0)
    if two_link is None:
        _check_conditioning(scenario, kinematics, path, q0)
    if scenario.path.joint_waypoints is not None:
        r = np.linspace(0.0, path.period, PATH_SAMPLES, endpoint=False)
        _check_clearance_along(
            scenario,
            r,
            lambda s: kinematics.forward(path.phi(float(s))),
            "the reference path f(phi(r))",
        )
    if scenario.arm.collision_spheres:
        _check_collision_spheres_clear(scenario, plant, path, q0)
        _check_factors_positive(scenario, plant, path, q0)
    return robot.ScenarioRobot(
        plant=plant, kinematics=kinematics, two_link=two_link, path=path, q0=q0
    )


def _robot_point_rows(robot_points, plant, rows, dimension: int) -> np.ndarray:
    """The robot's points (end effector first) at each row of joint
    positions, shape (rows, points, dimension)."""
    context = plant.CreateDefaultContext()
    points = np.empty((rows.shape[0], robot_points.count, dimension))
    for m, row in enumerate(rows):
        plant.SetPositions(context, row)
        points[m] = robot_points.positions(context)
    return points


def sphere_clearance_table(world, robot_points, plant, q) -> np.ndarray:
    """Each collision sphere's clearance to the wall (where it applies;
    +inf elsewhere) and each obstacle at the joint positions q, shape
    (spheres, l); for q of shape (m, nq), shape (m, spheres, l), the exact
    distances evaluated for all m at once."""
    from systems.navigation_function import shape_clearances

    q = np.asarray(q, dtype=float)
    rows = q.reshape(-1, q.shape[-1])
    points = _robot_point_rows(robot_points, plant, rows, world.dimension)
    count = len(world.spheres)
    # every sphere's centre at every q in one call per shape
    centres = points[:, 1:].reshape(-1, world.dimension)
    table = shape_clearances(centres, world).reshape(rows.shape[0], count, -1)
    radii = np.array([sphere.radius for sphere in world.spheres])
    table = table - radii[np.newaxis, :, np.newaxis]
    outside = [
        j for j, sphere in enumerate(world.spheres) if not sphere.inside_boundary
    ]
    table[:, outside, 0] = np.inf
    return table[0] if q.ndim == 1 else table


def least_sphere_clearance(world, robot_points, plant, q) -> tuple[int, float]:
    """(m, value): the least entry of sphere_clearance_table(world,
    robot_points, plant, q) for joint positions q of shape (M, nq), and the
    first m whose table holds it, as the whole table's min over spheres and
    shapes, then argmin over m, give them; an obstacle's exact distances are
    evaluated only where they can be the least over every sphere and m
    (systems.shapes.least_signed_distance, each sphere's radius as its
    row's offset)."""
    from systems.shapes import least_signed_distance, signed_distance

    rows = np.asarray(q, dtype=float)
    points = _robot_point_rows(robot_points, plant, rows, world.dimension)
    count = len(world.spheres)
    candidates = []  # (value, first m), per shape
    if count:
        # every sphere at every m, m-major as in the table (the same array,
        # so the same bits): a shape's first least row is then at the least m
        centres = points[:, 1:].reshape(-1, world.dimension)
        radii = np.array([sphere.radius for sphere in world.spheres])
        inside = np.array([sphere.inside_boundary for sphere in world.spheres])
        if inside.any():  # the wall: every centre in one call, as the table
            wall = -signed_distance(world.boundary, centres).reshape(-1, count)
            wall = np.where(inside, wall - radii, np.inf)
            row = int(np.argmin(wall))
            candidates.append((float(wall.flat[row]), row // count))
        for shape in world.obstacles:
            value, row = least_signed_distance(
                shape, centres, np.tile(radii, rows.shape[0])
            )
            candidates.append((value, row // count))
    values = np.array([value for value, _ in candidates])
    if values.size == 0:  # the whole table is +inf
        return 0, math.inf
    if np.any(np.isnan(values)):  # numpy's nan rules: the whole table
        table = sphere_clearance_table(world, robot_points, plant, rows)
        m = int(np.argmin(table.min(axis=(1, 2))))
        return m, float(table[m].min())
    least = float(values.min())
    return min(m for value, m in candidates if value == least), least


def _check_collision_spheres_clear(scenario, plant, path, q0) -> None:
    """Every collision sphere clear of every obstacle (and of the wall where
    it applies) at q(0), and by path.epsilon along the reference path phi(r):
    a path that drives a link into an obstacle cannot be tracked by any law."""
    from systems.kinematics import RobotPoints

    spheres = scenario.arm.collision_spheres_of_world()
    world = scenario.workspace.shape_world(spheres)
    d = world.dimension
    for j, sphere in enumerate(spheres):
        _check(
            plant.HasFrameNamed(sphere.frame),
            f"arm.collision_spheres[{j}].frame",
            f"the URDF has no frame named {sphere.frame!r}",
        )
    robot_points = RobotPoints(plant, scenario.arm.end_effector_frame, spheres, d)

    def describe(j, i):
        where = "the boundary" if i == 0 else f"workspace.obstacles[{i - 1}]"
        return f"arm.collision_spheres[{j}] (frame {spheres[j].frame!r})", where

    table = sphere_clearance_table(world, robot_points, plant, q0)
    j, i = np.unravel_index(int(np.argmin(table)), table.shape)
    sphere, where = describe(j, i)
    _check(
        table[j, i] > 0,
        "arm.collision_spheres",
        f"{sphere} starts {-table[j, i]:.6g} m inside {where} at q(0) = "
        f"{np.round(q0, 4).tolist()}; every sphere must start clear",
    )
    if path.period is not None:
        r = np.linspace(0.0, path.period, PATH_SAMPLES, endpoint=False)
    else:
        r = np.linspace(*path.curve.domain, PATH_SAMPLES)

    def least(s):
        table = sphere_clearance_table(world, robot_points, plant, path.phi(float(s)))
        return float(np.min(table))

    grid = np.array([path.phi(float(s)) for s in r])
    r_min, value = minimize_over_r(
        least, r, least=least_sphere_clearance(world, robot_points, plant, grid)
    )
    table = sphere_clearance_table(world, robot_points, plant, path.phi(float(r_min)))
    j, i = np.unravel_index(int(np.argmin(table)), table.shape)
    sphere, where = describe(j, i)
    epsilon = scenario.path.epsilon
    _check(
        value >= epsilon,
        "path",
        f"the reference path drives {sphere} within {value:.6g} m of {where} at "
        f"r = {r_min:.4f}; no law can track it there (every collision sphere "
        f"needs at least path.epsilon = {epsilon} m along the path)",
    )


def _check_factors_positive(scenario, plant, path, q0) -> None:
    """Every factor of Psi positive at q(0) and along phi(r) (PATH_SAMPLES
    points per lap) for the guarded collision spheres: the inflated cover of
    a superellipsoid (systems.shapes.inflated_for_sphere) is larger than the
    shape grown by the sphere's radius, so a sphere clear of a shape in
    Euclidean distance can still be inside its factor's zero set."""
    from systems.kinematics import RobotPoints
    from systems.navigation_function import ShapeWorld

    world = scenario.world()
    if not isinstance(world, ShapeWorld) or not world.spheres:
        return
    robot_points = RobotPoints(
        plant, scenario.arm.end_effector_frame, world.spheres, world.dimension
    )
    context = plant.CreateDefaultContext()
    arrays = float_kernel.pair_arrays(world)[:-1]

    def least(q):
        plant.SetPositions(context, q)
        points = robot_points.positions(context)
        # the factor's level has the factor's sign
        level, m = float_kernel.least_pair_level(points, *arrays)
        return level, world.pairs[m]

    def describe(pair):
        point = (
            "the end effector"
            if pair.point == 0
            else f"arm.collision_spheres[{pair.point - 1}]"
        )
        shape = (
            "the boundary"
            if pair.shape == 0
            else f"workspace.obstacles[{pair.shape - 1}]"
        )
        return point, shape

    value, pair = least(q0)
    point, shape = describe(pair)
    _check(
        value > 0,
        "arm.collision_spheres",
        f"{point} starts inside the cover of {shape} grown by its radius (the "
        "factor's zero set, larger than the Euclidean offset for a "
        "superellipsoid) at q(0); every factor of Psi must start positive",
    )
    if path.period is not None:
        r = np.linspace(0.0, path.period, PATH_SAMPLES, endpoint=False)
    else:
        r = np.linspace(*path.curve.domain, PATH_SAMPLES)
    for s in r:
        value, pair = least(path.phi(float(s)))
        point, shape = describe(pair)
        _check(
            value > 0,
            "path",
            f"the reference path drives {point} into the cover of {shape} grown "
            f"by its radius (the factor's zero set) at r = {s:.4f}; every factor "
            "of Psi must stay positive along the path",
        )


SINGULAR_VALUE_MARGIN = 0.01
"""sigma_min(J) below this (m/rad or m/m) counts as near-singular (any model)."""


def _check_conditioning(scenario, kinematics, path, q0) -> None:
    """sigma_min(J) >= SINGULAR_VALUE_MARGIN at q(0) and along the path."""
    sigma0 = kinematics.singular_values(q0)[-1]
    _check(
        sigma0 >= SINGULAR_VALUE_MARGIN,
        "initial.end_effector",
        f"q(0) = {np.round(q0, 4).tolist()} is near a singular configuration: the "
        f"Jacobian's smallest singular value is {sigma0:.3g}, below "
        f"{SINGULAR_VALUE_MARGIN}",
    )
    period = path.period or (path.curve.domain[1] - path.curve.domain[0])
    r = np.linspace(0.0, period, 720, endpoint=False)
    sigma = np.array([kinematics.singular_values(path.phi(float(s)))[-1] for s in r])
    i = int(np.argmin(sigma))
    _check(
        sigma[i] >= SINGULAR_VALUE_MARGIN,
        "path",
        f"passes near a singular configuration at r = {r[i]:.4f}: the Jacobian's "
        f"smallest singular value is {sigma[i]:.3g}, below {SINGULAR_VALUE_MARGIN}",
    )


def _check_reach(kinematics: TwoLinkKinematics, point, key: str, where: str = ""):
    cosine = kinematics.reach_cosine(point)
    if abs(cosine) >= 1.0:
        _fail(
            key,
            f"{point.round(4).tolist()}{where} is out of the arm's reach "
            f"({kinematics.l1 + kinematics.l2} m)",
        )
    if 1.0 - cosine**2 < SINGULAR_MARGIN**2:
        _fail(
            key,
            f"{point.round(4).tolist()}{where} is at the singular (fully "
            "stretched or folded) configuration, where the inverse kinematics "
            "is not a diffeomorphism",
        )


def find_spurious_minima(
    world,
    path: CirclePath,
    kinematics: TwoLinkKinematics,
    *,
    kappa: int,
    lam: float,
    k: float,
    targets: int = 24,
    grid: int = 200,
):
    """Minima of W = kU other than the target, for targets along the path.

    For each of `targets` points phi(r) on the path, W(q - phi, phi) is
    evaluated on a task-space grid over F (mapped to joint space by the
    inverse kinematics, a diffeomorphism there, so minima correspond); the
    grid's local minima away from the target are refined by gradient descent
    in joint space and kept if they converge to a critical point inside F.

    world is a SphereWorld, or a ShapeWorld without collision spheres (the
    end effector among shapes).

    Returns:
        A list of (r, p_WE, W) for each spurious minimum found.
    """
    center = world.boundary_center
    if isinstance(world, SphereWorld):
        half = np.array([world.boundary_radius] * 2)
    else:
        half = bounding_half_widths(world.boundary)
    xs = np.linspace(center[0] - half[0], center[0] + half[0], grid)
    ys = np.linspace(center[1] - half[1], center[1] + half[1], grid)
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    P = np.stack([X.ravel(), Y.ravel()], axis=1)
    d = P - kinematics.base
    l1, l2 = kinematics.l1, kinematics.l2
    cosine = (np.sum(d**2, axis=1) - l1**2 - l2**2) / (2 * l1 * l2)
    reachable = 1.0 - cosine**2 > SINGULAR_MARGIN**2
    theta2 = kinematics.elbow * np.arccos(np.clip(cosine, -1.0, 1.0))
    theta1 = np.arctan2(d[:, 1], d[:, 0]) - np.arctan2(
        l2 * np.sin(theta2), l1 + l2 * np.cos(theta2)
    )
    Q = np.stack([theta1, theta2], axis=1)
    if not isinstance(world, SphereWorld):
        log_factors = _log_factor_sums(P, world)
    found = []
    for r in np.linspace(0.0, path.period, targets, endpoint=False):
        phi = path.phi(r)
        # Joint-space errors wrapped to (-pi, pi] where the grid's theta_1
        # branch differs from the path's by a full turn.
        qbar = Q - phi
        qbar[:, 0] = (qbar[:, 0] + np.pi) % (2 * np.pi) - np.pi
        if isinstance(world, SphereWorld):
            W = navigation_values(qbar, P, world, kappa=kappa, lam=lam, k=k)
        else:
            W = _shape_navigation_values(qbar, log_factors, kappa, lam, k)
        W = np.where(reachable, W, np.inf).reshape(grid, grid)
        inner = W[1:-1, 1:-1]
        is_min = np.isfinite(inner)
        for di in (-1, 0, 1):
            for dj in (-1, 0, 1):
                if di or dj:
                    is_min &= inner < W[1 + di : grid - 1 + di, 1 + dj : grid - 1 + dj]
        for i, j in np.argwhere(is_min):
            index = (i + 1) * grid + (j + 1)
            if np.linalg.norm(qbar[index]) < 0.05:
                continue  # the target itself
            q = phi + qbar[index]
            result = _descend(q, phi, world, kinematics, kappa, lam, k)
            if result is not None:
                p, value = result
                if all(np.linalg.norm(p - f[1]) > 1e-3 or f[0] != r for f in found):
                    found.append((float(r), p, float(value)))
    return found


def _descend(q, phi, world, kinematics, kappa, lam, k, iterations: int = 400):
    """Gradient descent on W(q - phi) from q; (p_WE, W) of a spurious minimum."""
    step = 1e-2
    W, grad, _ = _potential(q, phi, world, kinematics, kappa, lam, k)
    for _ in range(iterations):
        if np.linalg.norm(grad) < 1e-9 * k:
            break
        trial = q - step * grad / max(1.0, np.linalg.norm(grad))
        try:
            W_trial, grad_trial, _ = _potential(
                trial, phi, world, kinematics, kappa, lam, k
            )
        except ValueError:
            W_trial = np.inf
        if W_trial < W:
            q, W, grad = trial, W_trial, grad_trial
            step *= 1.5
        else:
            step *= 0.3
            if step < 1e-14:
                break
    p = kinematics.forward(q)
    if isinstance(world, SphereWorld):
        inside = np.min(clearances(p, world)) > 0
    else:
        inside = np.min(factor_levels(p[np.newaxis, :], world)) > 0
    converged_elsewhere = np.linalg.norm(q - phi) > 1e-3 and inside
    if converged_elsewhere and np.linalg.norm(grad) < 1e-6 * k:
        return p, W
    return None


def bounding_half_widths(shape) -> np.ndarray:
    """Half the width of the shape's axis-aligned bounding box, per axis."""
    from systems.shapes import support

    d = shape.center.size
    return np.array([support(shape, np.eye(d)[i]) - shape.center[i] for i in range(d)])


def _log_factor_sums(P: np.ndarray, world) -> np.ndarray:
    """sum of log h(O) over the end effector's factors at each point of P
    (a ShapeWorld without collision spheres), -inf outside F."""
    from systems.navigation_function import saturated_factor

    total = np.zeros(P.shape[0])
    for pair in world.pairs:
        values = _shape_values(pair.function, P, pair.wall)
        if world.influence is not None:
            values = np.array(
                [saturated_factor(v, np.zeros(1), pair.saturation)[0] for v in values]
            )
        with np.errstate(divide="ignore", invalid="ignore"):
            total += np.where(values > 0.0, np.log(np.maximum(values, 1e-300)), -np.inf)
    return total


def _shape_values(shape, P: np.ndarray, wall: bool) -> np.ndarray:
    """systems.shapes.shape_function's value at every row of P (float), in
    numpy: the same formula, vectorised over the points (tested against it)."""
    sign = -1.0 if wall else 1.0
    offsets = P - shape.center
    radius = getattr(shape, "radius", None)
    if radius is not None:
        return sign * (np.sum(offsets * offsets, axis=1) - radius * radius)
    z = (offsets @ shape.rotation) / shape.semi_axes
    t = np.max(np.abs(z), axis=1)
    safe = np.where(t > 0.0, t, 1.0)
    sigma = np.sum((z / safe[:, np.newaxis]) ** shape.exponent, axis=1)
    n2 = np.where(t > 0.0, t * t * sigma ** (2.0 / shape.exponent), 0.0)
    return sign * shape.a_min**2 * (n2 - 1.0)


def _shape_navigation_values(qbar, log_factors, kappa, lam, k) -> np.ndarray:
    """W = k U at many points from the log-sums of their factors (+inf
    outside F), as navigation_values."""
    inside = np.isfinite(log_factors)
    with np.errstate(divide="ignore", invalid="ignore"):
        log_psi = np.log(lam) + np.where(inside, log_factors, 0.0)
        s = np.sum(qbar**2, axis=1)
        log_s = np.log(s)
        log_a = np.logaddexp(kappa * log_s, log_psi)
        W = k * np.exp(log_s - log_a / kappa)
    W = np.where(s > 0.0, W, 0.0)
    return np.where(inside, W, np.inf)


def _potential(q, phi, world, kinematics, kappa, lam, k):
    if not isinstance(world, SphereWorld):
        from systems.navigation_function import shape_navigation_value_and_gradients

        return shape_navigation_value_and_gradients(
            q - phi,
            kinematics.forward(q)[np.newaxis, :],
            kinematics.jacobian(q)[np.newaxis, :, :],
            world,
            kappa=kappa,
            lam=lam,
            k=k,
            q=q,
        )
    return navigation_value_and_gradients(
        q - phi,
        kinematics.forward(q),
        kinematics.jacobian(q),
        world,
        kappa=kappa,
        lam=lam,
        k=k,
    )


PLATEAU = 1e-6
"""k - kU(0) below this: the proposed law waits on the plateau U = 1."""


def log_factor_product(scenario, plant, q) -> float:
    """log prod O of every factor of Psi (without lambda) at the joint
    positions q, for the scenario's SphereWorld or ShapeWorld.

    Raises:
        ValueError: a factor is <= 0 (q is not in F).
    """
    return factor_product_evaluator(scenario, plant)(q)


def factor_product_evaluator(scenario, plant):
    """q -> log prod O of every factor of Psi at q (see log_factor_product)."""
    from systems.kinematics import RobotPoints
    from systems.navigation_function import (
        ShapeWorld,
        factor_values,
        joint_limit_factors,
    )

    world = scenario.world()
    spheres = world.spheres if isinstance(world, ShapeWorld) else ()
    points = RobotPoints(
        plant, scenario.arm.end_effector_frame, spheres, robot.task_dimension(scenario)
    )
    context = plant.CreateDefaultContext()

    def evaluate(q) -> float:
        plant.SetPositions(context, np.asarray(q, dtype=float))
        p = points.positions(context)
        if isinstance(world, ShapeWorld):
            values = factor_values(p, world)[0]
            if world.joint_limits:
                limits = joint_limit_factors(np.asarray(q, float), world.joint_limits)
                values = np.concatenate([values, limits[0]])
        else:
            values = obstacle_functions(p[0], world)[0]
        if not np.all(values > 0.0):
            raise ValueError("a point of the robot is outside F")
        return float(np.sum(np.log(values)))

    return evaluate


def resolve_start_potential(scenario, model) -> float | None:
    """lambda for ``controller.start_potential`` W0: the lambda with which
    kU(0) = W0 at the start (q(0), r(0)).

    With s0 = ||q(0) - phi(r(0))||^2 and P0 the product of the factors at
    q(0), U(0) = s0 / (s0^kappa + lambda P0)^(1/kappa) = W0 / k gives

        log lambda = kappa log s0 + log((k / W0)^kappa - 1) - log P0.

    W0 below gamma4 lets r move from the start (beta(W0) > 0); many factors
    make P0 small, and a lambda chosen for the path (potential_width) can
    leave kU(0) on the plateau at k. For ``initial.r0: nearest`` the r(0)
    that minimises kU depends on lambda: three rounds of (r(0), lambda)
    settle it (the minimiser moves by less than the scan's step after one).

    Returns:
        The lambda, or None when start_potential is not given.

    Raises:
        ValueError: the start is on the path (s0 = 0), where U(0) = 0.
    """
    c = scenario.controller
    if c.start_potential is None:
        return None
    evaluate = factor_product_evaluator(scenario, model.plant)
    q0, path = model.q0, model.path
    log_p0 = evaluate(q0)
    # log((k / W0)^kappa - 1), without overflow for a tiny W0
    x = c.kappa * math.log(c.k / c.start_potential)
    tail = x + math.log(-math.expm1(-x)) if x > 1.0 else math.log(math.expm1(x))

    def solve(r0):
        s0 = float(np.sum((q0 - path.phi(float(r0))) ** 2))
        if not s0 > 0.0:
            raise ValueError(
                "the start lies on the path at r(0), where kU(0) = 0 for any lambda"
            )
        return _finite_lambda(c.kappa * math.log(s0) + tail - log_p0)

    r0 = scenario.initial.r0
    if r0 != "nearest":
        return solve(r0)
    period = path.period or 2.0 * np.pi
    grid = np.linspace(0.0, period, 720, endpoint=False)
    r = grid[int(np.argmin([np.sum((q0 - path.phi(float(x))) ** 2) for x in grid]))]
    lam = solve(r)
    for _ in range(3):
        trial = scenario.copy()
        trial.controller.lambda_ = lam
        controller = robot.make_controller(trial, model.plant, path, trial.world())
        r = minimize_over_r(
            lambda x, controller=controller: controller.potential(q0, x)[0], grid
        )[0]
        lam = solve(r)
    return lam


def resolve_potential_width(scenario, model) -> float | None:
    """lambda for ``controller.potential_width`` w: the lambda with which the
    geometric mean of Psi^(1/kappa) along the reference path phi(r) is w^2.

    Psi^(1/kappa) is where the potential saturates: U = s / (s^kappa +
    Psi)^(1/kappa) reaches 2^(-1/kappa) of its ceiling (0.917 for kappa = 8)
    at ||qbar|| = Psi^(1/(2 kappa)). So w is the tracking error, in the
    joints' units (rad, or m), at which the pull stops growing: a number a
    person can choose, where lambda is in units of m^(-2N) for N factors.

    Returns:
        The lambda, or None when potential_width is not given.
    """
    c = scenario.controller
    if c.potential_width is None:
        return None
    evaluate = factor_product_evaluator(scenario, model.plant)
    path = model.path
    if path.period is not None:
        r = np.linspace(0.0, path.period, 720, endpoint=False)
    else:
        r = np.linspace(*path.curve.domain, 720)
    mean_log = float(np.mean([evaluate(path.phi(float(x))) for x in r]))
    return _finite_lambda(2.0 * c.kappa * math.log(c.potential_width) - mean_log)


def _finite_lambda(log_lambda: float) -> float:
    """exp(log_lambda), or ValueError when it is not a positive finite double."""
    if not -700.0 < log_lambda < 700.0:
        raise ValueError(
            f"gives lambda = exp({log_lambda:.4g}), outside the range of a double "
            "(1e-304 to 1e304); choose a value nearer the path's scale"
        )
    return math.exp(log_lambda)


def plateau_risks(scenario, model) -> list[str]:
    """Whether the proposed law starts on the plateau U = 1: kU(0) within
    PLATEAU of k, where beta = 0 freezes r and the pull is proportional to
    1 - U (many factors, or a small lambda).

    Returns:
        One sentence if so (empty: not).
    """
    c = scenario.controller
    if c.law in ("quadratic", CBF_QP):
        return []
    controller = robot.make_controller(
        scenario, model.plant, model.path, scenario.world()
    )
    q0 = model.q0
    r0 = scenario.initial.r0
    if r0 == "nearest":
        period = model.path.period or 2.0 * np.pi
        grid = np.linspace(0.0, period, 720, endpoint=False)
        r0 = minimize_over_r(lambda r: controller.potential(q0, r)[0], grid)[0]
    W0 = float(controller.potential(q0, float(r0))[0])
    if c.k - W0 > PLATEAU:
        return []
    return [
        f"controller.lambda: kU(0) = {W0:.9g} is within {c.k - W0:.2g} of "
        f"k = {c.k:g}: Psi is so small on the path (many factors, or a small "
        "lambda) that U is 1 to within 1e-6 at the start, beta = 0 freezes r "
        "and the pull is proportional to 1 - U, so the arm barely moves; raise "
        "lambda, or give controller.potential_width"
    ]


def numerical_exit_risks(scenario, model) -> list[str]:
    """Why a run of this scenario may leave F although the law cannot.

    Two checks, at the start (q(0), r(0), at rest):
      - the commanded torque u(0) against the model's effort limits, which
        MultibodyPlant enforces by clipping (then the loop is not (19));
      - with a zero-order hold, the spectral radius of the held loop at the
        target phi(r(0)) (systems/sampled_loop.py), with the navigation
        function's Hessian there, K = 2 k Psi(phi)^(-1/kappa) I.
    Measured on the paper's scenario: k = 1e12 gives |u(0)| = 1.7e8 times the
    1000 N m limit and a spectral radius of 7.8e6; the shipped gains give
    0.0017 and 0.99965. A steep navigation function near an obstacle (kappa =
    200 with the 1 ms hold) is not seen here: run time reports it
    (summary.json collision.cause "sampling").

    Returns:
        One sentence per risk found (empty: none).
    """
    from systems.sampled_loop import held_loop_spectral_radius

    c, impl = scenario.controller, scenario.implementation
    plant, path, q0 = model.plant, model.path, model.q0
    world = scenario.world()
    controller = robot.make_controller(scenario, plant, path, world)
    r0 = scenario.initial.r0
    if r0 == "nearest":
        period = path.period or 2.0 * np.pi
        grid = np.linspace(0.0, period, 720, endpoint=False)
        r0 = minimize_over_r(lambda r: controller.potential(q0, r)[0], grid)[0]
    r0 = float(r0)
    context = controller.CreateDefaultContext()
    controller.get_input_port().FixValue(
        context, np.concatenate([q0, np.zeros(plant.num_velocities())])
    )
    controller.SetInitialState(context, q0, r0)
    u0 = controller.GetOutputPort("generalized_force").Eval(context)
    risks = []
    effort = np.abs(np.linalg.pinv(plant.MakeActuationMatrix()) @ u0)
    limit = plant.GetEffortUpperLimits()
    ratio = float(np.max(effort / limit))
    if ratio >= 1.0:
        j = int(np.argmax(effort / limit))
        risks.append(
            f"controller: the commanded torque at t = 0 is {effort[j]:.3g} on "
            f"actuator {j} (0-based), {ratio:.3g} times the model's effort limit of "
            f"{limit[j]:g} (arm.urdf); the plant clips it, and a clipped loop is "
            "not the law (19), which may leave F"
        )
    if impl.sample_period > 0.0:
        q_d = path.phi(r0)
        plant_context = plant.CreateDefaultContext()
        plant.SetPositions(plant_context, q_d)
        M = plant.CalcMassMatrix(plant_context)
        if c.law in ("quadratic", CBF_QP):  # cbf_qp: its nominal law's
            hessian = 2.0
        else:
            log_psi = math.log(c.lambda_) + log_factor_product(scenario, plant, q_d)
            hessian = 2.0 * math.exp(-log_psi / c.kappa)
        rho = held_loop_spectral_radius(
            M=M,
            D=joint_damping(plant),
            D1=np.diag(c.D1),
            stiffness=c.k * hessian * np.eye(plant.num_positions()),
            sample_period=impl.sample_period,
            filter_time_constant=impl.filter_time_constant,
        )
        if rho >= 1.0:
            risks.append(
                f"implementation.sample_period: with {impl.sample_period:g} s (and "
                f"the {impl.filter_time_constant:g} s filter) the held loop is "
                f"unstable at the target for these gains (spectral radius "
                f"{rho:.3g} >= 1, controller.k = {c.k:g}); a run may leave F "
                "through the hold, not through the law"
            )
    return risks
