"""The scenario file: a typed dataclass loaded by Drake's YAML loader.

The keys of ``models/paper_experiment.yaml`` are a public contract: scripts
outside the project write such files. Keys may be added, never renamed.
YAML is read only by ``pydrake.common.yaml.yaml_load_typed`` against these
dataclasses (no arbitrary object construction).
"""

import copy
import dataclasses
import functools
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pydrake.common.yaml import yaml_dump, yaml_load, yaml_load_typed
from pydrake.systems.analysis import SimulatorConfig

from diagrams.validation import (
    NavigationFunctionWarning,
    NumericalExitWarning,
    PlateauWarning,
    ScenarioError,
    check_arm,
    check_lead_in,
    check_structure,
    check_values,
    find_spurious_minima,
    numerical_exit_risks,
    plateau_risks,
    resolve_potential_width,
    resolve_start_potential,
)
from systems.cbf_qp_controller import CBF_QP, NOMINAL_LAW, CbfParameters
from systems.navigation_function import CollisionSphere, ShapeWorld, SphereWorld
from systems.path_tracking_controller import ControllerParameters

__all__ = [
    "NavigationFunctionWarning",
    "NumericalExitWarning",
    "PlateauWarning",
    "Scenario",
    "ScenarioError",
    "ScenarioWarning",
    "load_scenario",
    "validate_scenario",
]

REQUIRED = {"required": True}
"""Field metadata: the key must be present in a scenario file."""


@dataclass
class CollisionSphereConfig:
    """``arm.collision_spheres[j]``: a ball on a link kept clear of the obstacles."""

    frame: str = field(default="", metadata=REQUIRED)
    offset: list[float] = field(
        default_factory=lambda: [0.0, 0.0, 0.0], metadata=REQUIRED
    )  # the centre in `frame` [m]
    radius: float = field(default=0.0, metadata=REQUIRED)  # [m], >= 0
    inside_boundary: bool = False  # whether the wall applies to it


@dataclass
class Arm:
    urdf: str = "package://navtrack/two_link_arm.urdf"
    end_effector_frame: str = "end_effector"
    collision_spheres: list[CollisionSphereConfig] = field(default_factory=list)
    # false: the spheres only are measured (summary.json min_clearance_spheres),
    # as an end-effector-only run of the same robot; Psi and the exit test
    # leave them out
    guard_collision_spheres: bool = True
    # true: each joint with position limits adds the factor
    # (q_i - qmin_i)(qmax_i - q_i) / h_i^2 to Psi (joint_limits.py), so g < k
    # keeps every joint strictly inside its range
    joint_limits: bool = False
    # [rad or m]: q(0) and phi(r) must stay this far inside every limit
    joint_limit_margin: float = 0.02

    def collision_spheres_of_world(self) -> tuple:
        """The collision spheres as the navigation function's CollisionSphere."""
        return tuple(
            CollisionSphere(
                frame=s.frame,
                offset=np.asarray(s.offset, dtype=float),
                radius=float(s.radius),
                inside_boundary=bool(s.inside_boundary),
            )
            for s in self.collision_spheres
        )


@functools.lru_cache(maxsize=16)
def arm_joint_limits(urdf: str) -> tuple:
    """The model's joint position limits (systems.kinematics.
    model_joint_limits), read once per model file."""
    from diagrams.robot import load_plant
    from systems.kinematics import model_joint_limits

    return model_joint_limits(load_plant(urdf))


@dataclass
class Circle:
    """A wall or an obstacle: a circle (sphere) of ``radius``, or a
    superellipsoid of ``semi_axes``, ``exponent`` and ``rotation``
    (systems/shapes.py); exactly one of radius and semi_axes."""

    center: list[float] = field(default_factory=lambda: [0.0, 0.0], metadata=REQUIRED)
    radius: float | None = None
    semi_axes: list[float] | None = None
    exponent: int | None = None  # even, >= 2; default 2
    rotation: list[float] | None = None  # 2-D [theta], 3-D [roll, pitch, yaw] [rad]

    @property
    def is_sphere(self) -> bool:
        """Whether it is given by its radius."""
        return self.semi_axes is None

    def shape(self):
        """The systems.shapes Sphere or Superellipsoid."""
        from systems.shapes import shape_from_config

        return shape_from_config(
            self.center,
            radius=self.radius,
            semi_axes=self.semi_axes,
            exponent=self.exponent,
            rotation=self.rotation,
        )


Shape = Circle
"""A wall or an obstacle (the historical name Circle is kept)."""


@dataclass
class Workspace:
    boundary: Circle = field(default_factory=Circle, metadata=REQUIRED)
    obstacles: list[Circle] = field(default_factory=list)

    @property
    def spheres_only(self) -> bool:
        """Whether the wall and every obstacle are given by a radius."""
        return all(c.is_sphere for c in (self.boundary, *self.obstacles))

    def sphere_world(self) -> SphereWorld:
        """The workspace F as the navigation function's SphereWorld.

        Raises:
            ValueError: a shape is not a sphere (use Scenario.world()).
        """
        if not self.spheres_only:
            raise ValueError(
                "the workspace has shapes other than spheres: use Scenario.world()"
            )
        return SphereWorld.make(
            self.boundary.center,
            self.boundary.radius,
            [o.center for o in self.obstacles] or np.zeros((0, 2)),
            [o.radius for o in self.obstacles],
        )

    def shape_world(self, spheres: tuple = (), influence=None) -> ShapeWorld:
        """The workspace F as a ShapeWorld, with the given collision spheres
        and influence distance (ShapeWorld.influence)."""
        return ShapeWorld(
            boundary=self.boundary.shape(),
            obstacles=tuple(o.shape() for o in self.obstacles),
            spheres=tuple(spheres),
            influence=None if influence is None else float(influence),
        )


@dataclass
class PathCircle:
    center: list[float] = field(default_factory=lambda: [0.0, 0.0], metadata=REQUIRED)
    radius: float = field(default=1.0, metadata=REQUIRED)
    normal: list[float] | None = None  # 3-D only: the circle's axis


PATH_KINDS = ("circle", "waypoints", "joint_waypoints")
"""A path gives exactly one of these keys."""


@dataclass
class PathConfig:
    circle: PathCircle | None = None
    waypoints: list[list[float]] | None = None  # task space, a closed C^2 spline
    joint_waypoints: list[list[float]] | None = None  # joint space, the same spline
    direction: str | None = None  # circles only; None is counterclockwise
    speed: float = field(default=0.5, metadata=REQUIRED)
    speed_law: str = "task"
    # the posture rule of a task-space path when the model has more joints
    # than task coordinates (systems/posture.py): q_rest and the weights w_i
    rest_posture: list[float] | None = None
    posture_weights: list[float] | None = None
    epsilon: float = 0.005  # (as2): the least clearance of phi_x to F's boundary [m]
    # the lead-in from q(0) onto the path (diagrams/lead_in.py): whether,
    # its joint speed [rad/s] (null: the path's own at the join, at least
    # 1.0), its joint acceleration bound [rad/s^2] (null: the path's own, at
    # least 5), the planner's clearance margin [m] and its time budget [s]
    lead_in: bool = False
    lead_in_speed: float | None = None
    lead_in_acceleration: float | None = None
    lead_in_clearance: float = 0.02
    lead_in_planning_time: float = 30.0

    @property
    def kind(self) -> str | None:
        """The one of PATH_KINDS that is set (None if none or several are)."""
        given = [name for name in PATH_KINDS if getattr(self, name) is not None]
        return given[0] if len(given) == 1 else None


@dataclass
class Initial:
    # q(0) from exactly one of: end_effector with elbow, end_effector with
    # joint_guess, joints
    end_effector: list[float] | None = None
    elbow: str | None = None  # two-joint planar arms: the closed-form branch
    joint_guess: list[float] | None = None  # any model: Newton's start for q(0)
    joints: list[float] | None = None  # q(0) itself, one entry per joint
    r0: float | str = 0.0  # a number, or "nearest"


@dataclass
class CbfConfig:
    alpha: float = 10.0  # the exponential CBF's double pole [1/s]
    torque_limit: float | None = None  # |u_j| <= this (N m or N); null: none


@dataclass
class ControllerConfig:
    law: str = "proposed"
    kappa: int = 8
    lambda_: float = 256.0  # the YAML key is `lambda`, see below
    k: float = 10.0
    D1: list[float] = field(default_factory=lambda: [60.0, 12.0])
    D2: list[float] = field(default_factory=lambda: [30.0, 6.0])
    gamma1: float = 1.0
    gamma2: float = 10.0
    gamma3: float = 0.8
    gamma4: float = 5.0
    cbf: CbfConfig = field(default_factory=CbfConfig)  # law cbf_qp only
    # lambda stated as a tracking error [rad or m]: the geometric mean of
    # Psi^(1/kappa) along the path is its square (validation.
    # resolve_potential_width); lambda is then derived, not given
    potential_width: float | None = None
    # lambda stated as the target for kU(0) at the start, in (0, k)
    # (validation.resolve_start_potential)
    start_potential: float | None = None
    # [m]: a shape farther than this from a point of the robot does not enter
    # Psi (each factor saturates at 1, navigation_function.saturated_factor);
    # null: the paper's factors
    influence_distance: float | None = None


def _rename_field(cls, attribute: str, key: str) -> None:
    """Makes the dataclass field `attribute` load from and dump to `key`.

    `lambda` is the paper's name and the contract's key, but a Python keyword,
    so it cannot be a field name. Drake's loader reads field names from
    dataclasses.fields() and sets them with setattr, so renaming the Field and
    aliasing the attribute to the same storage keeps both spellings in step.
    """
    fields = {}
    for name, f in cls.__dataclass_fields__.items():
        if name == attribute:
            f.name = key
            name = key
        fields[name] = f
    cls.__dataclass_fields__ = fields
    setattr(
        cls,
        attribute,
        property(
            lambda self: self.__dict__[key],
            lambda self, value: self.__dict__.__setitem__(key, value),
        ),
    )


_rename_field(ControllerConfig, "lambda_", "lambda")


@dataclass
class Implementation:
    filter_time_constant: float = 0.0
    sample_period: float = 0.0
    coulomb_friction: list[float] = field(default_factory=list)  # [] is none
    friction_compensation: bool = False
    friction_smoothing_velocity: float = 0.01
    # where the controller's kinematics and dynamics terms come from: auto,
    # the compiled model of the chain (systems/chain_model.py) where it
    # covers the model, else the plant's calls; true: the chain, or a
    # refusal; false: the plant
    chain_model: bool | str = "auto"


def _default_simulator_config() -> SimulatorConfig:
    # Error-controlled RK3 at accuracy 1e-7, with steps as long as the
    # accuracy allows (up to Drake's default 0.1 s): leaving F is found by a
    # witness function inside any step, and the summary's extremes are taken
    # over points at most 1 ms apart (the integrator's dense output fills in
    # longer steps; diagrams/run_scenario.py).
    return SimulatorConfig(
        integration_scheme="runge_kutta3",
        max_step_size=0.1,
        accuracy=1e-7,
        use_error_control=True,
    )


@dataclass
class Simulation:
    duration: float = 20.0
    simulator_config: SimulatorConfig = field(default_factory=_default_simulator_config)


@dataclass
class Hardware:
    """``hardware``: the controller as an LCM client of a robot's driver
    (diagrams/lcm_controller.py); no other script reads it."""

    driver: str = "panda"  # diagrams.robot_drivers.DRIVERS
    # whether the torque command includes the gravity compensation -tau_g(q):
    # false for a driver whose robot adds it (the Franka Control Interface),
    # true with drake-franka-driver's --remove_gravity_compensation
    command_includes_gravity: bool = False
    # [s] the first commands scale the law's torque (without gravity) from 0
    # to 1 over this time, so that the torque rate stays within the robot's
    # limit; 0: the law's torque from the first command
    ramp_in_time: float = 0.1
    # [s] the watchdog: a status older than this (wall clock) stops the loop
    status_timeout: float = 0.1


@dataclass
class Scenario:
    arm: Arm = field(default_factory=Arm)
    workspace: Workspace = field(default_factory=Workspace, metadata=REQUIRED)
    path: PathConfig = field(default_factory=PathConfig, metadata=REQUIRED)
    initial: Initial = field(default_factory=Initial, metadata=REQUIRED)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    implementation: Implementation = field(default_factory=Implementation)
    simulation: Simulation = field(default_factory=Simulation)
    hardware: Hardware = field(default_factory=Hardware)

    @property
    def uses_shapes(self) -> bool:
        """Whether the scenario protects more than the end effector among
        spheres: collision spheres on the links, or shapes other than spheres."""
        guarded = self.arm.guard_collision_spheres and bool(self.arm.collision_spheres)
        saturated = self.controller.influence_distance is not None
        limited = self.arm.joint_limits
        return guarded or saturated or limited or not self.workspace.spheres_only

    def world(self) -> SphereWorld | ShapeWorld:
        """The workspace F with what must stay in it: a SphereWorld (the end
        effector among spheres, the paper's case, whose numbers are today's),
        or a ShapeWorld (collision spheres, other shapes)."""
        if not self.uses_shapes:
            return self.workspace.sphere_world()
        spheres = ()
        if self.arm.guard_collision_spheres:
            spheres = self.arm.collision_spheres_of_world()
        world = self.workspace.shape_world(
            spheres, influence=self.controller.influence_distance
        )
        if self.arm.joint_limits:
            world = dataclasses.replace(
                world, joint_limits=arm_joint_limits(self.arm.urdf)
            )
        return world

    def measured_world(self) -> ShapeWorld | None:
        """The ShapeWorld whose collision spheres summary.json measures
        (guarded or not), or None without collision spheres."""
        if not self.arm.collision_spheres:
            return None
        return self.workspace.shape_world(self.arm.collision_spheres_of_world())

    def controller_parameters(self) -> ControllerParameters:
        """The controller's design parameters, with friction compensation.

        For the cbf_qp law, those of its nominal law (quadratic).
        """
        c, impl = self.controller, self.implementation
        friction = np.asarray(impl.coulomb_friction or [0.0] * len(c.D1), dtype=float)
        return ControllerParameters(
            law=NOMINAL_LAW if c.law == CBF_QP else c.law,
            kappa=int(c.kappa),
            lam=float(c.lambda_),
            k=float(c.k),
            D1=np.diag(c.D1),
            D2=np.diag(c.D2),
            gamma1=c.gamma1,
            gamma2=c.gamma2,
            gamma3=c.gamma3,
            gamma4=c.gamma4,
            friction_coefficients=(
                friction if impl.friction_compensation else np.zeros_like(friction)
            ),
            friction_smoothing_velocity=impl.friction_smoothing_velocity,
            chain_model=impl.chain_model,
        )

    def cbf_parameters(self) -> CbfParameters:
        """The cbf_qp law's safety-filter parameters (``controller.cbf``)."""
        cbf = self.controller.cbf
        limit = cbf.torque_limit
        return CbfParameters(
            alpha=float(cbf.alpha),
            torque_limit=None if limit is None else float(limit),
        )

    def __reduce__(self):
        # Picklable (process pools, Dask) through its YAML text: Drake's
        # SimulatorConfig does not pickle.
        return (scenario_from_yaml, (self.to_yaml(),))

    def to_yaml(self) -> str:
        """The scenario as YAML text that scenario_from_yaml reads back."""
        return yaml_dump(self.to_dict())

    def copy(self) -> "Scenario":
        """A deep copy (dataclasses.replace cannot rebuild the `lambda` field)."""
        return copy.deepcopy(self)

    def to_dict(self) -> dict:
        """The scenario as plain data, with the YAML's keys."""
        return dataclasses.asdict(
            self,
            dict_factory=lambda items: {
                key: (
                    _simulator_config_dict(v) if isinstance(v, SimulatorConfig) else v
                )
                for key, v in items
            },
        )


def _simulator_config_dict(config: SimulatorConfig) -> dict:
    return {f.name: getattr(config, f.name) for f in SimulatorConfig.__fields__}


def scenario_from_yaml(text: str) -> Scenario:
    """A Scenario from YAML text, unchecked (for text that Scenario.to_yaml wrote)."""
    return yaml_load_typed(schema=Scenario, data=text)


def load_scenario(filename, *, check_navigation_function: bool = True) -> Scenario:
    """Loads and checks a scenario file.

    The YAML is read twice by Drake's loaders, never by a constructing one:
    the plain data (``yaml_load``) is checked against the schema so that an
    error names its key, then ``yaml_load_typed`` builds the dataclasses.
    A relative ``arm.urdf`` path is taken relative to the scenario file.

    Args:
        filename: the scenario YAML file.
        check_navigation_function: search for minima of kU other than the
            target and warn (NavigationFunctionWarning) when some are found.

    Raises:
        ScenarioError: the file cannot be read, or a value is invalid; the
            message names the key.
    """
    path = Path(filename)
    if not path.is_file():
        raise ScenarioError(f"{filename}: no such scenario file")
    try:
        data = yaml_load(filename=str(path))
    except Exception as error:
        mark = getattr(error, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(error, "problem", None) or str(error).splitlines()[0]
        raise ScenarioError(f"{filename}: not valid YAML{where}: {problem}") from None
    if not isinstance(data, dict):
        raise ScenarioError(
            f"{filename}: must be a mapping of the scenario's keys, got {data!r:.60}"
        )
    _drop_removed_simulator_keys(data)
    check_structure(data, Scenario)
    controller = data.get("controller")
    derived = {"potential_width", "start_potential"}
    if isinstance(controller, dict) and "lambda" in controller:
        given = sorted(derived & set(controller))
        if given:
            raise ScenarioError(
                f"{filename}: controller: give lambda or {given[0]}, not both "
                f"({given[0]} derives lambda)"
            )
    try:
        scenario = yaml_load_typed(schema=Scenario, data=yaml_dump(data))
    except Exception as error:
        raise ScenarioError(f"{filename}: {error}") from None
    urdf = scenario.arm.urdf
    if "://" not in urdf and not Path(urdf).is_absolute():
        scenario.arm.urdf = str((path.parent / urdf).resolve())
    validate_scenario(scenario, check_navigation_function=check_navigation_function)
    return scenario


REMOVED_SIMULATOR_KEYS = ("publish_every_time_step",)
"""SimulatorConfig keys that newer drake releases removed (1.58 removed
publish_every_time_step); a scenario may still give them."""


class ScenarioWarning(UserWarning):
    """A scenario key that is accepted but has no effect here."""


def _drop_removed_simulator_keys(data: dict) -> None:
    """Removes, with a warning, SimulatorConfig keys this drake does not have."""
    simulation = data.get("simulation")
    config = (
        simulation.get("simulator_config") if isinstance(simulation, dict) else None
    )
    if not isinstance(config, dict):
        return  # check_structure names what is wrong
    known = {f.name for f in SimulatorConfig.__fields__}
    for key in REMOVED_SIMULATOR_KEYS:
        if key in config and key not in known:
            value = config.pop(key)
            warnings.warn(
                f"simulation.simulator_config.{key}: has no effect with this drake "
                f"release, which removed it from SimulatorConfig (got {value!r}); "
                "ignored",
                ScenarioWarning,
                stacklevel=3,
            )


def validate_scenario(scenario: Scenario, *, check_navigation_function: bool = True):
    """Checks a scenario's values, geometry and arm (see diagrams/validation.py).

    Returns:
        The diagrams.robot.ScenarioRobot the scenario describes.

    Raises:
        ScenarioError: naming the first invalid key and why.
    """
    check_structure(scenario.to_dict(), Scenario)
    check_values(scenario)
    model = check_arm(scenario)
    check_lead_in(scenario, model)
    for key, resolve in (
        ("potential_width", resolve_potential_width),
        ("start_potential", resolve_start_potential),
    ):
        try:
            resolved = resolve(scenario, model)
        except ValueError as error:
            raise ScenarioError(f"controller.{key}: {error}") from None
        if resolved is not None:
            scenario.controller.lambda_ = resolved
    quadratic_potential = scenario.controller.law in ("quadratic", CBF_QP)
    if check_navigation_function and not quadratic_potential:
        warn_about_spurious_minima(scenario, model)
    for risk in numerical_exit_risks(scenario, model):
        warnings.warn(risk, NumericalExitWarning, stacklevel=3)
    for risk in plateau_risks(scenario, model):
        warnings.warn(risk, PlateauWarning, stacklevel=3)
    return model


def warn_about_spurious_minima(scenario: Scenario, model) -> list:
    """Warns when kU has minima other than the target (kappa too small?).

    The search maps a task-space grid through the two-joint arm's closed-form
    inverse kinematics, so it runs for such arms only (``initial.elbow``).

    Returns:
        The spurious minima found, as (r, p_WE, W).
    """
    world = scenario.world()
    if model.two_link is None or getattr(world, "spheres", ()):
        return []
    c = scenario.controller
    found = find_spurious_minima(
        world,
        model.path,
        model.two_link,
        kappa=c.kappa,
        lam=c.lambda_,
        k=c.k,
    )
    if found:
        listed = "; ".join(
            f"x = ({x[0]:.3f}, {x[1]:.3f}) with kU = {W:.3f} "
            f"for the target at r = {r:.2f}"
            for r, x, W in found[:5]
        )
        more = f" and {len(found) - 5} more" if len(found) > 5 else ""
        warnings.warn(
            f"controller.kappa = {c.kappa} may be too small: (26) has minima other "
            f"than the target at {listed}{more}; the arm can stall there",
            NavigationFunctionWarning,
            stacklevel=3,
        )
    return found
