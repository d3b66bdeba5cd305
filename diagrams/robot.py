"""The robot a scenario describes: its plant, task-space kinematics, reference
path and initial joint positions.

The validation (diagrams/validation.py, which checks each step and names the
key) and the closed-loop diagram (diagrams/path_tracking.py) build them, and
the controller of the scenario's law, with the same functions, so what is
checked is what runs.

Which inverse kinematics:
    two-joint planar arm with ``initial.elbow`` and a circle: the closed form
        (systems.reference_path.CirclePath), the paper's results unchanged;
    anything else: Newton's method on the plant (systems.kinematics), started
        from ``initial.joint_guess`` (or, with ``initial.elbow``, from the
        closed form at the path's start) and continued along r;
    more joints than task coordinates: the posture rule (systems.posture),
        started from ``initial.joint_guess``, else ``path.rest_posture``,
        else ``initial.joints``, and continued along r.
"""

import dataclasses
import os
from dataclasses import dataclass

import numpy as np
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant

from models import ConfigureParser, load_arm
from systems.cbf_qp_controller import CBF_QP, CbfQpController
from systems.kinematics import PlantKinematics
from systems.navigation_function import SphereWorld
from systems.path_tracking_controller import PathTrackingController
from systems.posture import PostureRule, PostureSolver
from systems.reference_path import (
    CirclePath,
    JointSpacePath,
    PostureTaskPath,
    ReferencePath,
    TaskSpacePath,
    TwoLinkKinematics,
)
from systems.task_curves import CircleCurve, PeriodicSplineCurve


@dataclass
class ScenarioRobot:
    """What a checked scenario's model gives (diagrams.validation.check_arm).

    Attributes:
        plant: the finalized plant of the model file alone.
        kinematics: x = f(q) of any model.
        two_link: the two-joint planar arm's closed form, or None.
        path: the joint-space reference path phi(r).
        q0: q(0) for ``initial.end_effector``.
    """

    plant: MultibodyPlant
    kinematics: PlantKinematics
    two_link: TwoLinkKinematics | None
    path: ReferencePath
    q0: np.ndarray


def task_dimension(scenario) -> int:
    """d, the number of task coordinates: the length of the wall's centre."""
    return len(scenario.workspace.boundary.center)


def load_plant(urdf: str) -> MultibodyPlant:
    """The finalized continuous-time plant of the model file, alone."""
    plant = MultibodyPlant(0.0)
    load_arm(plant, urdf)
    plant.Finalize()
    return plant


def elbow_sign(scenario) -> int | None:
    """+1 or -1 for ``initial.elbow``, None when the scenario has none."""
    elbow = scenario.initial.elbow
    return None if elbow is None else (1 if elbow == "positive" else -1)


def two_link_kinematics(scenario, plant: MultibodyPlant) -> TwoLinkKinematics | None:
    """The closed form of a two-joint planar arm, when ``initial.elbow`` is set.

    Raises:
        ValueError: the model is not such an arm.
    """
    sign = elbow_sign(scenario)
    if sign is None:
        return None
    frame = plant.GetFrameByName(scenario.arm.end_effector_frame)
    return TwoLinkKinematics.from_plant(plant, frame, sign)


def plant_kinematics(scenario, plant: MultibodyPlant) -> PlantKinematics:
    """x = f(q), the first d world coordinates of the end-effector frame."""
    return PlantKinematics(
        plant, scenario.arm.end_effector_frame, task_dimension(scenario)
    )


def task_curve(path_config):
    """The task-space curve of ``path.circle`` or ``path.waypoints``."""
    if path_config.circle is not None:
        circle = path_config.circle
        return CircleCurve(
            center=circle.center,
            radius=circle.radius,
            normal=circle.normal,
            direction=path_config.direction or "counterclockwise",
        )
    return PeriodicSplineCurve(path_config.waypoints)


def uses_closed_form(scenario) -> bool:
    """Whether the path is the paper's: a circle tracked by the two-link closed form."""
    return scenario.initial.elbow is not None and scenario.path.circle is not None


def reference_path(
    scenario,
    kinematics: PlantKinematics,
    two_link: TwoLinkKinematics | None,
) -> ReferencePath:
    """The scenario's joint-space reference path phi(r).

    Raises:
        ValueError: the curve is invalid; systems.kinematics.IKError: the
            inverse kinematics fails or does not close (the message says
            where on the path).
    """
    p = scenario.path
    if p.joint_waypoints is not None:
        return JointSpacePath(
            curve=PeriodicSplineCurve(p.joint_waypoints),
            speed=p.speed,
            speed_law=p.speed_law,
            kinematics=kinematics,
        )
    if uses_closed_form(scenario):
        return CirclePath(
            center=p.circle.center,
            radius=p.circle.radius,
            kinematics=two_link,
            direction=p.direction or "counterclockwise",
            speed=p.speed,
            speed_law=p.speed_law,
        )
    # a tabulated branch (seconds for the Panda) is built once per process
    # for the same model file and keys: validation and the diagram share it
    key = _tabulated_path_key(scenario)
    cached = _TABULATED_PATHS.get(key)
    if cached is not None:
        return cached
    path = _tabulated_path(scenario, kinematics, two_link)
    _TABULATED_PATHS[key] = path
    while len(_TABULATED_PATHS) > _TABULATED_PATHS_KEPT:
        _TABULATED_PATHS.pop(next(iter(_TABULATED_PATHS)))
    return path


_TABULATED_PATHS: dict = {}
_TABULATED_PATHS_KEPT = 8
"""The latest tabulated paths (TaskSpacePath, PostureTaskPath), by
_tabulated_path_key. A path is immutable once tabulated."""


def _tabulated_path_key(scenario) -> tuple:
    """What a tabulated path depends on: the model file (by name and
    modification time and size, so that an edited file is tabulated
    afresh), the end-effector frame, the task dimension, and the path and
    initial keys it reads (the guess, the elbow, the posture rule's seed and
    rest posture)."""
    p, init = scenario.path, scenario.initial
    urdf = scenario.arm.urdf
    filename = urdf
    if "://" in urdf:
        parser = Parser(MultibodyPlant(0.0))
        ConfigureParser(parser)
        filename = parser.package_map().ResolveUrl(urdf)
    stat = os.stat(filename)
    return (
        urdf,
        os.path.abspath(filename),
        stat.st_mtime_ns,
        stat.st_size,
        scenario.arm.end_effector_frame,
        task_dimension(scenario),
        repr(scenario.path),
        repr(scenario.initial.elbow),
        repr(scenario.initial.joint_guess),
        # the posture rule's seed and rest posture, which may fall back on
        # initial.joints (and only then depend on the start)
        repr(
            next(
                (
                    v
                    for v in (init.joint_guess, p.rest_posture, init.joints)
                    if v is not None
                ),
                None,
            )
        ),
    )


def _tabulated_path(scenario, kinematics, two_link) -> ReferencePath:
    p = scenario.path
    curve = task_curve(p)
    if is_redundant(scenario, kinematics):
        return PostureTaskPath(
            curve=curve,
            kinematics=kinematics,
            guess=posture_seed(scenario),
            rule=posture_rule(scenario),
            speed=p.speed,
            speed_law=p.speed_law,
        )
    if two_link is not None:
        guess = two_link.inverse(curve.evaluate(curve.domain[0])[0])
    else:
        guess = np.asarray(scenario.initial.joint_guess, dtype=float)
    return TaskSpacePath(
        curve=curve,
        kinematics=kinematics,
        guess=guess,
        speed=p.speed,
        speed_law=p.speed_law,
    )


def is_redundant(scenario, kinematics: PlantKinematics) -> bool:
    """Whether the model has more joints than task coordinates (nq > d)."""
    return kinematics.num_positions > task_dimension(scenario)


def posture_rule(scenario) -> PostureRule:
    """The posture rule of ``path.rest_posture`` and ``path.posture_weights``.

    The rest posture defaults to ``initial.joint_guess``, else
    ``initial.joints``; the weights to all 1.
    """
    p, init = scenario.path, scenario.initial
    rest = next(
        v for v in (p.rest_posture, init.joint_guess, init.joints) if v is not None
    )
    return PostureRule.make(rest, p.posture_weights)


def posture_seed(scenario) -> np.ndarray:
    """Where the posture rule's branch starts at r = 0: ``initial.joint_guess``,
    else ``path.rest_posture``, else ``initial.joints``."""
    p, init = scenario.path, scenario.initial
    seed = next(
        v for v in (init.joint_guess, p.rest_posture, init.joints) if v is not None
    )
    return np.asarray(seed, dtype=float)


def initial_joint_positions(
    scenario,
    kinematics: PlantKinematics,
    two_link: TwoLinkKinematics | None,
    end_effector=None,
) -> np.ndarray:
    """q(0): ``initial.joints``, or for ``initial.end_effector`` (or
    `end_effector`) the closed form on the elbow branch, or Newton's method
    from ``initial.joint_guess``; with nq > d, the posture rule's solution
    at x(0) (the path's rest posture and weights) by Newton's method from
    ``initial.joint_guess``.

    Raises:
        ValueError: out of reach (closed form) or systems.kinematics.IKError.
    """
    if end_effector is None and scenario.initial.joints is not None:
        return np.array(scenario.initial.joints, dtype=float)
    x0 = np.asarray(
        scenario.initial.end_effector if end_effector is None else end_effector,
        dtype=float,
    )
    if two_link is not None:
        return two_link.inverse(x0)
    init = scenario.initial
    guess = np.asarray(
        init.joint_guess if init.joint_guess is not None else init.joints, float
    )
    if is_redundant(scenario, kinematics):
        return PostureSolver(kinematics, posture_rule(scenario)).solve(x0, guess)[0]
    return kinematics.inverse(x0, guess)


def reference_task_points(
    path: ReferencePath, kinematics: PlantKinematics, count: int = 721
) -> tuple[np.ndarray, np.ndarray]:
    """(r, f(phi(r))): the task-space path the controller tracks, over one lap.

    For an open path, over the curve's domain instead.
    """
    if path.period is not None:
        r = np.linspace(0.0, path.period, count)
    else:
        r = np.linspace(*path.curve.domain, count)
    points = np.array([kinematics.forward(path.phi(float(ri))) for ri in r])
    return r, points


def make_controller(
    scenario,
    plant: MultibodyPlant,
    path: ReferencePath,
    world: SphereWorld,
    *,
    continue_outside_F: bool = False,
    default_state=None,
) -> PathTrackingController | CbfQpController:
    """The controller of ``controller.law``: a PathTrackingController, or for
    cbf_qp a CbfQpController (float only).

    Args:
        continue_outside_F: see ControllerParameters.continue_outside_F.
        default_state: (g, r) of the controller's default context.
    """
    params = dataclasses.replace(
        scenario.controller_parameters(), continue_outside_F=continue_outside_F
    )
    frame = scenario.arm.end_effector_frame
    if scenario.controller.law == CBF_QP:
        return CbfQpController(
            plant, frame, path, world, params, scenario.cbf_parameters(), default_state
        )
    return PathTrackingController(plant, frame, path, world, params, default_state)
