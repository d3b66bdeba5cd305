"""The scenario file: a typed dataclass loaded by Drake's YAML loader.

The keys of ``models/paper_experiment.yaml`` are a public contract: scripts
outside the project write such files. Keys may be added, never renamed.
YAML is read only by ``pydrake.common.yaml.yaml_load_typed`` against these
dataclasses (no arbitrary object construction).
"""

import copy
import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pydrake.common.yaml import yaml_load_typed
from pydrake.systems.analysis import SimulatorConfig

from systems.navigation_function import SphereWorld
from systems.path_tracking_controller import LAWS, ControllerParameters


class ScenarioError(ValueError):
    """A scenario that cannot be simulated; the message names the YAML key."""


@dataclass
class Arm:
    urdf: str = "package://navtrack/two_link_arm.urdf"
    end_effector_frame: str = "end_effector"


@dataclass
class Circle:
    center: list[float] = field(default_factory=lambda: [0.0, 0.0])
    radius: float = 1.0


@dataclass
class Workspace:
    boundary: Circle = field(default_factory=Circle)
    obstacles: list[Circle] = field(default_factory=list)

    def sphere_world(self) -> SphereWorld:
        """The workspace F as the navigation function's SphereWorld."""
        return SphereWorld.make(
            self.boundary.center,
            self.boundary.radius,
            [o.center for o in self.obstacles] or np.zeros((0, 2)),
            [o.radius for o in self.obstacles],
        )


@dataclass
class PathConfig:
    circle: Circle = field(default_factory=Circle)
    direction: str = "counterclockwise"
    speed: float = 0.5
    speed_law: str = "task"


@dataclass
class Initial:
    end_effector: list[float] = field(default_factory=lambda: [0.0, 0.0])
    elbow: str = "positive"
    r0: float | str = 0.0  # a number, or "nearest"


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
    coulomb_friction: list[float] = field(default_factory=lambda: [0.0, 0.0])
    friction_compensation: bool = False
    friction_smoothing_velocity: float = 0.01


def _default_simulator_config() -> SimulatorConfig:
    # Error-controlled RK3 with steps of at most 1 ms: every maximum in the
    # summary is taken over steps no longer than the paper's sampling period.
    return SimulatorConfig(
        integration_scheme="runge_kutta3",
        max_step_size=1e-3,
        accuracy=1e-7,
        use_error_control=True,
    )


@dataclass
class Simulation:
    duration: float = 20.0
    simulator_config: SimulatorConfig = field(default_factory=_default_simulator_config)


@dataclass
class Scenario:
    arm: Arm = field(default_factory=Arm)
    workspace: Workspace = field(default_factory=Workspace)
    path: PathConfig = field(default_factory=PathConfig)
    initial: Initial = field(default_factory=Initial)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    implementation: Implementation = field(default_factory=Implementation)
    simulation: Simulation = field(default_factory=Simulation)

    def controller_parameters(self) -> ControllerParameters:
        """The controller's design parameters, with friction compensation."""
        c, impl = self.controller, self.implementation
        friction = np.asarray(impl.coulomb_friction, dtype=float)
        return ControllerParameters(
            law=c.law,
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
        )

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


def load_scenario(filename) -> Scenario:
    """Loads and checks a scenario file.

    A relative ``arm.urdf`` path is taken relative to the scenario file.

    Raises:
        ScenarioError: the file cannot be read, or a value is invalid; the
            message names the key.
    """
    path = Path(filename)
    if not path.is_file():
        raise ScenarioError(f"{filename}: no such scenario file")
    try:
        scenario = yaml_load_typed(schema=Scenario, filename=str(path))
    except RuntimeError as error:
        raise ScenarioError(f"{filename}: {error}") from None
    urdf = scenario.arm.urdf
    if "://" not in urdf and not Path(urdf).is_absolute():
        scenario.arm.urdf = str((path.parent / urdf).resolve())
    validate_scenario(scenario)
    return scenario


def _check(condition: bool, key: str, message: str) -> None:
    if not condition:
        raise ScenarioError(f"{key}: {message}")


def _check_finite(value, key: str) -> None:
    if isinstance(value, bool):
        return
    if isinstance(value, (int, float)):
        _check(math.isfinite(value), key, f"must be a finite number, got {value}")
    elif isinstance(value, (list, tuple)):
        for i, item in enumerate(value):
            _check_finite(item, f"{key}[{i}]")
    elif isinstance(value, dict):
        for name, item in value.items():
            _check_finite(item, f"{key}.{name}" if key else name)


def validate_scenario(scenario: Scenario) -> None:
    """Checks the values the simulation relies on.

    Raises:
        ScenarioError: naming the first invalid key and why.
    """
    _check_finite(scenario.to_dict(), "")
    ws = scenario.workspace
    _check(
        len(ws.boundary.center) == 2,
        "workspace.boundary.center",
        f"must have 2 entries, got {len(ws.boundary.center)}",
    )
    _check(
        ws.boundary.radius > 0,
        "workspace.boundary.radius",
        f"must be > 0, got {ws.boundary.radius}",
    )
    for i, obstacle in enumerate(ws.obstacles):
        key = f"workspace.obstacles[{i}]"
        _check(
            len(obstacle.center) == 2,
            f"{key}.center",
            f"must have 2 entries, got {len(obstacle.center)}",
        )
        _check(
            obstacle.radius > 0, f"{key}.radius", f"must be > 0, got {obstacle.radius}"
        )
    p = scenario.path
    _check(
        len(p.circle.center) == 2,
        "path.circle.center",
        f"must have 2 entries, got {len(p.circle.center)}",
    )
    _check(
        p.circle.radius > 0, "path.circle.radius", f"must be > 0, got {p.circle.radius}"
    )
    _check(
        p.direction in ("counterclockwise", "clockwise"),
        "path.direction",
        f"must be counterclockwise or clockwise, got {p.direction!r}",
    )
    _check(p.speed >= 0, "path.speed", f"must be >= 0, got {p.speed}")
    _check(
        p.speed_law in ("task", "joint"),
        "path.speed_law",
        f"must be task or joint, got {p.speed_law!r}",
    )
    init = scenario.initial
    _check(
        len(init.end_effector) == 2,
        "initial.end_effector",
        f"must have 2 entries, got {len(init.end_effector)}",
    )
    _check(
        init.elbow in ("positive", "negative"),
        "initial.elbow",
        f"must be positive or negative, got {init.elbow!r}",
    )
    _check(
        not isinstance(init.r0, str) or init.r0 == "nearest",
        "initial.r0",
        f"must be a number or 'nearest', got {init.r0!r}",
    )
    c = scenario.controller
    _check(
        c.law in LAWS,
        "controller.law",
        f"must be one of {', '.join(LAWS)}, got {c.law!r}",
    )
    _check(
        c.kappa >= 1, "controller.kappa", f"must be a positive integer, got {c.kappa}"
    )
    _check(c.lambda_ > 0, "controller.lambda", f"must be > 0, got {c.lambda_}")
    _check(c.k >= 1, "controller.k", f"must be >= 1 (Corollary 1), got {c.k}")
    _check(
        0 < c.gamma4 < c.k,
        "controller.gamma4",
        f"must be in (0, k) = (0, {c.k}), got {c.gamma4}",
    )
    _check(
        scenario.simulation.duration > 0,
        "simulation.duration",
        f"must be > 0, got {scenario.simulation.duration}",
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
    _check(
        impl.friction_smoothing_velocity > 0,
        "implementation.friction_smoothing_velocity",
        f"must be > 0, got {impl.friction_smoothing_velocity}",
    )
