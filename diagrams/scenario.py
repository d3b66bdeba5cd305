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


def key(doc: str, *, units: str = "", check: str = "", required: bool = False):
    """Field metadata documenting a scenario key: the one source of the
    scenario reference (docs/reference/scenario.md).

    Args:
        doc: what the key does (Markdown; `code` in backticks).
        units: the value's units, empty when it has none.
        check: the function of diagrams/validation.py that refuses a bad
            value, and the rule.
        required: the key must be present in a scenario file.
    """
    return {"doc": doc, "units": units, "check": check, "required": required}


@dataclass
class CollisionSphereConfig:
    """``arm.collision_spheres[j]``: a ball on a link kept clear of the obstacles."""

    frame: str = field(
        default="",
        metadata=key(
            "The link frame the sphere is fixed in.",
            check="`_check_collision_spheres` (not empty), `check_arm` (a frame "
            "of the model)",
            required=True,
        ),
    )
    offset: list[float] = field(
        default_factory=lambda: [0.0, 0.0, 0.0],
        metadata=key(
            "The sphere's centre in `frame` (3 numbers). Its task point p_j(q) "
            "is the first d coordinates of that point's world position.",
            units="m",
            check="`_check_collision_spheres`: 3 numbers",
            required=True,
        ),
    )  # the centre in `frame` [m]
    radius: float = field(
        default=0.0,
        metadata=key(
            "The sphere's radius r_j: against an obstacle the sphere gives the "
            "factor of the obstacle inflated by r_j, against the wall that of "
            "the wall deflated by r_j.",
            units="m",
            check="`_check_collision_spheres`: >= 0, and smaller than the wall's "
            "radius (or least semi-axis) under the wall; "
            "`_check_collision_spheres_clear`: clear of every obstacle (and of "
            "the wall where it applies) at q(0) and by `path.epsilon` along "
            "phi(r)",
            required=True,
        ),
    )  # [m], >= 0
    inside_boundary: bool = field(
        default=False,
        metadata=key(
            "Whether the wall applies to the sphere (false: the obstacles "
            "only; the arm's base usually stands on the wall).",
        ),
    )  # whether the wall applies to it


@dataclass
class Arm:
    urdf: str = field(
        default="package://navtrack/two_link_arm.urdf",
        metadata=key(
            "The robot's model file: `package://navtrack/...` for the shipped "
            "models (`models.ConfigureParser`), an absolute path, or a path "
            "relative to the scenario file (taken relative to it).",
            check="`check_arm`: the file exists and parses, every joint is "
            "actuated, nq = nv = nu >= d",
        ),
    )
    end_effector_frame: str = field(
        default="end_effector",
        metadata=key(
            "The frame whose origin is the task point: x is the first d "
            "coordinates of its origin in the world. The end effector is "
            "always guarded, against the wall and every obstacle.",
            check="`check_arm`: the frame exists",
        ),
    )
    collision_spheres: list[CollisionSphereConfig] = field(
        default_factory=list,
        metadata=key(
            "Balls on the links kept out of the obstacles, each a factor of Psi "
            "(`python -m diagrams.collision_spheres --urdf FILE` prints a block "
            "that covers a model's collision geometry). Empty: the end effector "
            "only, the paper's case.",
            check="`_check_collision_spheres`, `_check_collision_spheres_clear`",
        ),
    )
    # false: the spheres only are measured (summary.json min_clearance_spheres),
    # as an end-effector-only run of the same robot; Psi and the exit test
    # leave them out
    guard_collision_spheres: bool = field(
        default=True,
        metadata=key(
            "Whether the collision spheres are guarded. false: they are only "
            "measured (`summary.json` `min_clearance_spheres`), as an "
            "end-effector-only run of the same robot (`--end-effector-only`); "
            "Psi and the exit test leave them out.",
        ),
    )
    # true: each joint with position limits adds the factor
    # (q_i - qmin_i)(qmax_i - q_i) / h_i^2 to Psi (joint_limits.py), so g < k
    # keeps every joint strictly inside its range
    joint_limits: bool = field(
        default=False,
        metadata=key(
            "true: each joint that has both position limits in the URDF adds the "
            "factor (q_i - qmin_i)(qmax_i - q_i) / h_i^2 to Psi, so g < k keeps "
            "every joint strictly inside its range; an exit at a limit is "
            "reported as `collision` with `obstacle: joint_limit`.",
            check="`_check_joint_limits`: the model has some, and q(0) and phi(r) "
            "(3600 samples per lap) stay `arm.joint_limit_margin` inside every "
            "one",
        ),
    )
    # [rad or m]: q(0) and phi(r) must stay this far inside every limit
    joint_limit_margin: float = field(
        default=0.02,
        metadata=key(
            "How far inside every joint limit q(0) and phi(r) must stay.",
            units="rad or m",
            check="`check_values`: >= 0; `_check_joint_limits`",
        ),
    )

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

    center: list[float] = field(
        default_factory=lambda: [0.0, 0.0],
        metadata=key(
            "The shape's centre, d coordinates. The length of "
            "`workspace.boundary.center` is the task dimension d (2 or 3).",
            units="m",
            check="`check_values`: d = 2 or 3, d entries everywhere",
            required=True,
        ),
    )
    radius: float | None = field(
        default=None,
        metadata=key(
            "A circle (sphere in 3-D) of this radius rho: the obstacle function "
            "(14) or (15). A shape gives exactly one of `radius` and "
            "`semi_axes`.",
            units="m",
            check="`_check_sphere_workspace` / `_check_shape`: > 0, exactly one "
            "of radius and semi_axes; obstacles strictly inside the wall and "
            "pairwise disjoint",
        ),
    )
    semi_axes: list[float] | None = field(
        default=None,
        metadata=key(
            "A superellipsoid of these semi-axes a_j (d positive numbers): with "
            "y = R^T (x - c), S(y) = sum_j (y_j / a_j)^p and n(y)^2 = S(y)^(2/p), "
            "an obstacle has O(x) = a_min^2 (n(y)^2 - 1) and a wall O(x) = "
            "a_min^2 (1 - n(y)^2).",
            units="m",
            check="`_check_shape`: d numbers, all > 0; obstacles strictly inside "
            "the wall and pairwise disjoint by exact distances between convex "
            "shapes",
        ),
    )
    exponent: int | None = field(
        default=None,
        metadata=key(
            "The superellipsoid's exponent p (null: 2, an ellipse); 8 gives a "
            "rounded box. Not with `radius`.",
            check="`_check_shape`: an even integer from 2 to 1000 (beyond it a "
            "double cannot evaluate the shape function near the surface: "
            "`systems.shapes.MAX_EVALUATED_EXPONENT`)",
        ),
    )  # even, >= 2; default 2
    rotation: list[float] | None = field(
        default=None,
        metadata=key(
            "The superellipsoid's orientation R: in 2-D one angle, in 3-D "
            "[roll, pitch, yaw] (null: none). Not with `radius`.",
            units="rad",
            check="`_check_shape`: 1 (2-D) or 3 (3-D) angles",
        ),
    )  # 2-D [theta], 3-D [roll, pitch, yaw] [rad]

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
    boundary: Circle = field(
        default_factory=Circle,
        metadata=key(
            "O_1, the wall: the workspace F is the inside of it less the "
            "obstacles. A circle gives a round arena, a superellipsoid with a "
            "large exponent a room with rounded corners.",
            check="`_check_sphere_workspace` / `_check_shape_workspace`",
            required=True,
        ),
    )
    obstacles: list[Circle] = field(
        default_factory=list,
        metadata=key(
            "O_2 ... O_l, the obstacles (`collision.obstacle` and "
            "`min_clearance.obstacles` of `summary.json` count them from 0).",
            check="`_check_sphere_workspace` / `_check_shape_workspace`: each "
            "strictly inside the wall, pairwise disjoint (the paper assumes it), "
            "in d dimensions",
        ),
    )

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
    center: list[float] = field(
        default_factory=lambda: [0.0, 0.0],
        metadata=key(
            "The path circle's centre c, d coordinates.",
            units="m",
            check="`_check_path_config`: d entries",
            required=True,
        ),
    )
    radius: float = field(
        default=1.0,
        metadata=key(
            "The path circle's radius R.",
            units="m",
            check="`_check_path_config`: > 0; (as2) along the path",
            required=True,
        ),
    )
    normal: list[float] | None = field(
        default=None,
        metadata=key(
            "3-D only: the circle's axis n. phi_x(r) = c + R (cos r e1 + s sin "
            "r e2) with e1 the unit projection of X on the plane (Y when X is "
            "parallel to n), e2 = n x e1, s = +1 counterclockwise about n.",
            check="`_check_path_config`: required and non-zero for a 3-D circle, "
            "none in 2-D",
        ),
    )  # 3-D only: the circle's axis


PATH_KINDS = ("circle", "waypoints", "joint_waypoints")
"""A path gives exactly one of these keys."""


@dataclass
class PathConfig:
    circle: PathCircle | None = field(
        default=None,
        metadata=key(
            "The path is a circle, 2-D or tilted in 3-D. `path` has exactly one "
            "of `circle`, `waypoints`, `joint_waypoints`.",
            check="`_check_path_config`: exactly one of the three",
        ),
    )
    waypoints: list[list[float]] | None = field(
        default=None,
        metadata=key(
            "The path is the closed cubic spline through these N >= 3 task-space "
            "points, with breaks 2 pi k / N and periodic end conditions (Drake's "
            "`CubicWithContinuousSecondDerivatives(..., periodic_end_condition="
            "True)`), traversed in the given order (no `direction`); mapped to "
            "joint space by Newton's method.",
            units="m",
            check="`_check_path_config`: at least 3 points of d entries, no point "
            "repeated after the one before it",
        ),
    )  # task space, a closed C^2 spline
    joint_waypoints: list[list[float]] | None = field(
        default=None,
        metadata=key(
            "The same spline in joint space, rows of nq entries.",
            units="rad or m",
            check="`_check_path_config`, `check_arm`: at least 3 rows of nq entries",
        ),
    )  # joint space, the same spline
    direction: str | None = field(
        default=None,
        metadata=key(
            "`counterclockwise` or `clockwise`, circles only; null is "
            "counterclockwise.",
            check="`_check_path_config`: one of the two; none with a spline",
        ),
    )  # circles only; None is counterclockwise
    speed: float = field(
        default=0.5,
        metadata=key(
            "v_d, the assigned speed. 0 freezes the path and gives the "
            "point-to-point controller (12) of Section 3.1.",
            units="m/s (speed_law task) or rad/s (joint)",
            check="`_check_path_config`: >= 0",
            required=True,
        ),
    )
    speed_law: str = field(
        default="task",
        metadata=key(
            "`task`: v(r) = v_d / ||dphi_x/dr||, the end-effector speed "
            "||xdot|| = v_d (the paper's stated objective and Fig. 5); `joint`: "
            "(11) as printed, the joint speed ||qdot|| = v_d. Works for every "
            "kind of path, with v'(r) exact.",
            check="`_check_path_config`: task or joint",
        ),
    )
    # the posture rule of a task-space path when the model has more joints
    # than task coordinates (systems/posture.py): q_rest and the weights w_i
    rest_posture: list[float] | None = field(
        default=None,
        metadata=key(
            "q_rest of the posture rule that picks the joint-space path of a "
            "task-space path when nq > d (systems/posture.py). Null: "
            "`initial.joint_guess`, else `initial.joints`; the branch starts from "
            "`initial.joint_guess`, else `path.rest_posture`, else `initial.joints`.",
            units="rad or m",
            check="`_check_posture_keys`: nq entries; refused for nq = d (the "
            "path fixes q) and with `joint_waypoints` (which give q itself)",
        ),
    )
    posture_weights: list[float] | None = field(
        default=None,
        metadata=key(
            "The posture rule's weights w_i (null: all 1).",
            check="`_check_posture_keys`: nq entries, each > 0; neither for nq = d "
            "nor with `joint_waypoints`",
        ),
    )
    epsilon: float = field(
        default=0.005,
        metadata=key(
            "Assumption (as2): the least clearance of the task-space path "
            "f(phi(r)) to the boundary of F (3600 samples per lap, the closest "
            "refined by golden-section search), and of every collision sphere "
            "along phi(r).",
            units="m",
            check="`_check_path_config`: > 0; `_check_path_clearance`, "
            "`_check_collision_spheres_clear`",
        ),
    )  # (as2): the least clearance of phi_x to F's boundary [m]
    # the lead-in from q(0) onto the path (diagrams/lead_in.py): whether,
    # its joint speed [rad/s] (null: the path's own at the join, at least
    # 1.0), its joint acceleration bound [rad/s^2] (null: the path's own, at
    # least 5), the planner's clearance margin [m] and its time budget [s]
    lead_in: bool = field(
        default=False,
        metadata=key(
            "false (the paper's method): the path is the scenario's. true: the "
            "path starts at q(0) and joins the scenario's path C^2, at "
            "`initial.r0` when it is a number, and for `nearest` by the rule of "
            "the lead-in page (`--lead-in` sets it).",
            check="`check_lead_in`: a start with no lead-in is refused in one "
            "sentence naming `path.lead_in`",
        ),
    )
    lead_in_speed: float | None = field(
        default=None,
        metadata=key(
            "The lead-in's joint-space speed ||qdot||. Null: the larger of 1 and "
            "the path's own joint speed at the join, at most half the least "
            "joint velocity limit.",
            units="rad/s",
            check="`_check_path_config`: > 0 and finite",
        ),
    )
    lead_in_acceleration: float | None = field(
        default=None,
        metadata=key(
            "The bound the lead-in's speed ramps are built for. Null: the larger "
            "of 5 and the path's own largest joint acceleration.",
            units="rad/s^2",
            check="`_check_path_config`: > 0 and finite",
        ),
    )
    lead_in_clearance: float = field(
        default=0.02,
        metadata=key(
            "The lead-in planner's least factor level.",
            units="m",
            check="`_check_path_config`: > 0 and finite",
        ),
    )
    lead_in_planning_time: float = field(
        default=30.0,
        metadata=key(
            "OMPL's time budget for the lead-in.",
            units="s",
            check="`_check_path_config`: > 0 and finite",
        ),
    )

    @property
    def kind(self) -> str | None:
        """The one of PATH_KINDS that is set (None if none or several are)."""
        given = [name for name in PATH_KINDS if getattr(self, name) is not None]
        return given[0] if len(given) == 1 else None


@dataclass
class Initial:
    # q(0) from exactly one of: end_effector with elbow, end_effector with
    # joint_guess, joints
    end_effector: list[float] | None = field(
        default=None,
        metadata=key(
            "The start x(0) in task space, d coordinates; q(0) from it with "
            "`elbow` or with `joint_guess`. `initial` gives q(0) by exactly one "
            "of `joints`, `end_effector` with `joint_guess`, and `end_effector` "
            "with `elbow`. With nq > d, q(0) is the posture rule's solution at "
            "x(0) from `joint_guess` (then required).",
            units="m",
            check="`check_values`: exactly one of end_effector and joints, d "
            "entries, in F; `check_arm`: within reach",
        ),
    )
    elbow: str | None = field(
        default=None,
        metadata=key(
            "Two-joint planar arms: `positive` or `negative`, the sign of "
            "theta_2 (the closed-form inverse kinematics' branch, also used for "
            "the path).",
            check="`check_values`: one of the two, not with `joints`, exactly one "
            "of elbow and joint_guess; `check_arm`: a two-joint arm, |sin "
            "theta_2| >= 0.01",
        ),
    )  # two-joint planar arms: the closed-form branch
    joint_guess: list[float] | None = field(
        default=None,
        metadata=key(
            "Any model: q(0) solves f(q) = `initial.end_effector` by Newton's "
            "method from it, and the path's branch starts from it too; it may "
            "accompany `joints` as the seed of the path's branch.",
            units="rad or m",
            check="`check_arm`: nq entries, Newton converges; "
            "`_check_posture_keys`: required with `end_effector` when nq > d",
        ),
    )  # any model: Newton's start for q(0)
    joints: list[float] | None = field(
        default=None,
        metadata=key(
            "q(0) itself, one entry per joint.",
            units="rad or m",
            check="`check_arm`: nq entries, f(q(0)) in F",
        ),
    )  # q(0) itself, one entry per joint
    r0: float | str = field(
        default=0.0,
        metadata=key(
            "The path parameter's start r(0): a number, or `nearest` (the r that "
            "minimises kU at q(0)), which works for every path.",
            units="rad",
            check="`check_values`: a finite number or nearest",
        ),
    )  # a number, or "nearest"


@dataclass
class CbfConfig:
    alpha: float = field(
        default=10.0,
        metadata=key(
            "The `cbf_qp` law's exponential CBF: both poles at -alpha, "
            "hdd_i + 2 alpha hd_i + alpha^2 h_i >= 0.",
            units="1/s",
            check="`check_values`: > 0",
        ),
    )  # the exponential CBF's double pole [1/s]
    torque_limit: float | None = field(
        default=None,
        metadata=key(
            "The `cbf_qp` law's bound on every |u_j| (null: none); "
            "`python -m diagrams.compare --torque-limit` reports the other laws' "
            "peaks against it.",
            units="N m, or N for prismatic joints",
            check="`check_values`: > 0 or null",
        ),
    )  # |u_j| <= this (N m or N); null: none


@dataclass
class ControllerConfig:
    law: str = field(
        default="proposed",
        metadata=key(
            "`proposed`: (33); `naive`: rdot = v(r), the dashed baseline of the "
            "paper's Fig. 3; `quadratic`: rdot = v(r) with U = ||qbar||^2, the "
            "free-space tracking controller of Section 3.2; `cbf_qp`: the "
            "quadratic law's force filtered by a control-barrier-function QP "
            "(`controller.cbf`). `--controller` overrides it.",
            check="`check_values`: one of the four",
        ),
    )
    kappa: int = field(
        default=8,
        metadata=key(
            "kappa of the navigation function (26).",
            check="`check_values`: a positive integer; a "
            "`NavigationFunctionWarning` when it looks too small (two-joint "
            "arm)",
        ),
    )
    lambda_: float = field(
        default=256.0,
        metadata=key(
            "lambda of the navigation function (26), or derived from "
            "`potential_width` or `start_potential` (then not given; "
            "`summary.json` `lambda` is the one used).",
            check="`check_values`: > 0; `load_scenario`: not with "
            "potential_width or start_potential; a `PlateauWarning` when kU(0) "
            "is within 1e-6 of k",
        ),
    )  # the YAML key is `lambda`, see below
    k: float = field(
        default=10.0,
        metadata=key(
            "The gain k of Corollary 1: kU replaces U in (19), (28), (33) and in beta.",
            check="`check_values`: >= 1 (Corollary 1); a `NumericalExitWarning` "
            "when u(0) exceeds the model's effort limit",
        ),
    )
    D1: list[float] = field(
        default_factory=lambda: [60.0, 12.0],
        metadata=key(
            "The diagonal of the matrix D1, one entry per joint.",
            check="`check_arm`: one entry per joint, D + D1 > D2 > 0 (D from "
            "the URDF's joint damping)",
        ),
    )
    D2: list[float] = field(
        default_factory=lambda: [30.0, 6.0],
        metadata=key(
            "The diagonal of the matrix D2, one entry per joint.",
            check="`check_arm`: one entry per joint, D + D1 > D2 > 0",
        ),
    )
    gamma1: float = field(
        default=1.0,
        metadata=key(
            "gamma_1 of the path-parameter law (33).",
            check="`check_values`: > 0",
        ),
    )
    gamma2: float = field(
        default=10.0,
        metadata=key(
            "gamma_2 of the path-parameter law (33).",
            check="`check_values`: > 0",
        ),
    )
    gamma3: float = field(
        default=0.8,
        metadata=key(
            "gamma_3 of the path-parameter law (33).",
            check="`check_values`: in [0.5, 1)",
        ),
    )
    gamma4: float = field(
        default=5.0,
        metadata=key(
            "gamma_4: beta vanishes on [gamma_4, k], so r is frozen while kU >= "
            "gamma_4.",
            check="`check_values`: in (0, k)",
        ),
    )
    cbf: CbfConfig = field(
        default_factory=CbfConfig,
        metadata=key(
            "The safety filter of the `cbf_qp` law (ignored by the other laws, "
            "but checked). The other `controller` keys are the nominal law's "
            "(k, D1, ...; `kappa`, `lambda` and the gammas are not used).",
        ),
    )  # law cbf_qp only
    # lambda stated as a tracking error [rad or m]: the geometric mean of
    # Psi^(1/kappa) along the path is its square (validation.
    # resolve_potential_width); lambda is then derived, not given
    potential_width: float | None = field(
        default=None,
        metadata=key(
            "lambda stated as a tracking error: the geometric mean of "
            "Psi^(1/kappa) along the path is its square "
            "(`validation.resolve_potential_width`); lambda is then derived, "
            "not given.",
            units="rad or m",
            check="`check_values`: > 0, at most one of potential_width and "
            "start_potential, not with `lambda`",
        ),
    )
    # lambda stated as the target for kU(0) at the start, in (0, k)
    # (validation.resolve_start_potential)
    start_potential: float | None = field(
        default=None,
        metadata=key(
            "lambda stated as the target for kU(0) at the start "
            "(`validation.resolve_start_potential`).",
            check="`check_values`: in (0, k), not with `lambda` or `potential_width`",
        ),
    )
    # [m]: a shape farther than this from a point of the robot does not enter
    # Psi (each factor saturates at 1, navigation_function.saturated_factor);
    # null: the paper's factors
    influence_distance: float | None = field(
        default=None,
        metadata=key(
            "A shape farther than this from a point of the robot does not enter "
            "Psi (each factor saturates at 1, "
            "`navigation_function.saturated_factor`); null: the paper's "
            "factors.",
            units="m",
            check="`check_values`: > 0",
        ),
    )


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
    filter_time_constant: float = field(
        default=0.0,
        metadata=key(
            "tau of the low-pass filter 1/(tau s + 1) on the measured velocity "
            "(0: none). The paper's hardware: 0.005.",
            units="s",
            check="`check_values`: >= 0",
        ),
    )
    sample_period: float = field(
        default=0.0,
        metadata=key(
            "The period of the zero-order hold on the controller's force (0: "
            "continuous). The paper's hardware: 0.001.",
            units="s",
            check="`check_values`: >= 0, at most 1e8 samples per run; a "
            "`NumericalExitWarning` when the held loop is unstable at the "
            "target",
        ),
    )
    coulomb_friction: list[float] = field(
        default_factory=list,
        metadata=key(
            "The smooth Coulomb friction coefficient of each joint, applied to "
            "the plant; may be left out ([] is none).",
            units="N m, or N for prismatic joints",
            check="`check_values`, `check_arm`: one per joint (or none), >= 0",
        ),
    )  # [] is none
    friction_compensation: bool = field(
        default=False,
        metadata=key(
            "Whether the controller compensates the Coulomb friction.",
        ),
    )
    friction_smoothing_velocity: float = field(
        default=0.01,
        metadata=key(
            "v_s of the smooth sign tanh(v / v_s) of the Coulomb friction.",
            units="rad/s (m/s for prismatic joints)",
            check="`check_values`: > 0",
        ),
    )
    # where the controller's kinematics and dynamics terms come from: auto,
    # the compiled model of the chain (systems/chain_model.py) where it
    # covers the model, else the plant's calls; true: the chain, or a
    # refusal; false: the plant
    chain_model: bool | str = field(
        default="auto",
        metadata=key(
            "`auto`: the controller takes f(q), the points' Jacobians, M(q), "
            "the bias term and gravity from a compiled model of the kinematic "
            "tree (systems/chain_model.py) wherever it covers the model, instead "
            "of calling the plant, and computes each stage in one compiled call "
            "(systems/stage_kernel.py; the `cbf_qp` law's barrier rows too, for "
            "a `SphereWorld`); elsewhere (a floating base, another joint type) "
            "the plant's calls. `true` asks for the chain; `false` keeps the "
            "plant's calls. `summary.json`'s `chain_model` says which one ran.",
            check="`check_values`: true, false or auto; `check_arm`: with true, "
            "a model the chain does not cover is refused in one sentence",
        ),
    )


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
    duration: float = field(
        default=20.0,
        metadata=key(
            "The simulated time of a run (`--duration` overrides it).",
            units="s",
            check="`check_values`: > 0",
        ),
    )
    simulator_config: SimulatorConfig = field(
        default_factory=_default_simulator_config,
        metadata=key(
            "Drake's `SimulatorConfig`, applied with `ApplySimulatorConfig`. "
            "Default: error-controlled RK3 (`runge_kutta3`), accuracy 1e-7, "
            "steps up to 0.1 s as the accuracy allows. drake 1.58 removed "
            "`publish_every_time_step`: a scenario that sets it still loads "
            "there, with a `ScenarioWarning` that it has no effect.",
            check="`check_values`: the integration scheme, accuracy and max_step_size",
        ),
    )


@dataclass
class Hardware:
    """``hardware``: the controller as an LCM client of a robot's driver
    (diagrams/lcm_controller.py); no other script reads it."""

    driver: str = field(
        default="panda",
        metadata=key(
            "The robot's driver whose messages the client speaks "
            "(`diagrams.robot_drivers.DRIVERS`): `panda`, drake-franka-driver's "
            "`lcmt_panda_command` / `lcmt_panda_status`.",
            check="`_check_hardware` (one of DRIVERS)",
        ),
    )
    command_includes_gravity: bool = field(
        default=False,
        metadata=key(
            "Whether the torque command includes the gravity compensation "
            "-tau_g(q): false for a driver whose robot adds it (the Franka "
            "Control Interface; run drake-franka-driver without "
            "`--remove_gravity_compensation`), true with "
            "`--remove_gravity_compensation`."
        ),
    )
    ramp_in_time: float = field(
        default=0.1,
        metadata=key(
            "The first commands scale the law's torque (without gravity) from "
            "0 to 1 over this time, so that the torque rate stays within the "
            "robot's limit; 0: the law's torque from the first command.",
            units="s",
            check="`_check_hardware` (>= 0 and finite)",
        ),
    )
    status_timeout: float = field(
        default=0.1,
        metadata=key(
            "The watchdog: a status older than this (wall clock) stops the "
            "client (`stale_status`).",
            units="s",
            check="`_check_hardware` (> 0 and finite)",
        ),
    )


@dataclass
class Scenario:
    arm: Arm = field(
        default_factory=Arm,
        metadata=key("The robot: its model file and what of it is guarded."),
    )
    workspace: Workspace = field(
        default_factory=Workspace,
        metadata=key("The workspace F: a wall and obstacles.", required=True),
    )
    path: PathConfig = field(
        default_factory=PathConfig,
        metadata=key("The reference path and its speed.", required=True),
    )
    initial: Initial = field(
        default_factory=Initial,
        metadata=key("The start q(0) (at rest) and r(0).", required=True),
    )
    controller: ControllerConfig = field(
        default_factory=ControllerConfig,
        metadata=key("The control law and its gains."),
    )
    implementation: Implementation = field(
        default_factory=Implementation,
        metadata=key(
            "The loop around the law: velocity filter, hold, friction, where "
            "the controller's terms come from."
        ),
    )
    simulation: Simulation = field(
        default_factory=Simulation,
        metadata=key("How long and how the loop is simulated."),
    )
    hardware: Hardware = field(
        default_factory=Hardware,
        metadata=key(
            "The controller as an LCM client of a robot's driver "
            "(`diagrams.lcm_controller`); no other command reads it."
        ),
    )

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

    def __deepcopy__(self, memo):
        # Field by field: without this, deepcopy would take __reduce__'s YAML
        # round trip (for pickling), which reads and checks the whole file
        # again (60 to 115 ms for the Panda example).
        other = object.__new__(type(self))
        memo[id(self)] = other
        for name, value in vars(self).items():
            setattr(other, name, copy.deepcopy(value, memo))
        return other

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
