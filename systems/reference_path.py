"""Reference paths phi(r) in joint space and the assigned path rate v(r).

A path is anything that implements :class:`ReferencePath`: at a path
parameter r it returns phi(r), phi'(r), phi''(r), the assigned rate v(r) and
its derivative v'(r) (a :class:`PathPoint`). The controller needs nothing else.

:class:`CirclePath` is the paper's path (Section 5): a circle phi_x(r) traced
by the end effector, mapped to joint space by the closed-form inverse
kinematics of the two-link arm, phi = f^-1(phi_x), with

    phi'  = J^-1 phi_x'                       (J = df/dq at phi)
    phi'' = J^-1 (phi_x'' - Jdot(phi, phi') phi')

Speed laws (PAPER_NOTES.md, "Speed law"):
    task  (default): v(r) = v_d / ||phi_x'(r)||, so ||xdot|| -> v_d [m/s],
                     the paper's stated objective and Fig. 5;
    joint:           v(r) = v_d / ||phi'(r)||, eq. (11) as printed, so
                     ||qdot|| -> v_d [rad/s].

All functions accept float or AutoDiffXd scalars. CirclePath.evaluate
computes float parameters with Python floats rather than numpy's tiny arrays
(the same formulas, about five times faster; the tests check that both paths
agree to 1e-12), because the controller evaluates it at every integrator stage.
"""

import abc
import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import pydrake.math as dmath
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import Frame

from systems import float_kernel


class PathPoint(NamedTuple):
    """The reference at one path parameter r (a NamedTuple: the controller
    makes one at every integrator stage, and a frozen dataclass costs three
    times as much to construct).

    Attributes:
        phi: phi(r), shape (n,).
        dphi: dphi/dr, shape (n,).
        ddphi: d^2phi/dr^2, shape (n,).
        v: the assigned path rate v(r) (dr/dt once converged).
        dv: dv/dr.
    """

    phi: np.ndarray
    dphi: np.ndarray
    ddphi: np.ndarray
    v: object
    dv: object


class ReferencePath(abc.ABC):
    """The interface the controller needs of a reference path."""

    @property
    @abc.abstractmethod
    def num_positions(self) -> int:
        """The dimension n of phi(r)."""

    @property
    def period(self) -> float | None:
        """The period of phi in r, or None for an open path."""
        return None

    @abc.abstractmethod
    def evaluate(self, r) -> PathPoint:
        """phi, phi', phi'', v and v' at r, computed together."""

    def phi(self, r) -> np.ndarray:
        return self.evaluate(r).phi

    def dphi(self, r) -> np.ndarray:
        return self.evaluate(r).dphi

    def ddphi(self, r) -> np.ndarray:
        return self.evaluate(r).ddphi

    def v(self, r):
        return self.evaluate(r).v

    def dv(self, r):
        return self.evaluate(r).dv


@dataclass(frozen=True)
class TwoLinkKinematics:
    """Closed-form kinematics of the planar two-link arm of Example 1.

    Attributes:
        l1: length of link 1 (joint 1 to joint 2) [m].
        l2: length of link 2 (joint 2 to the end effector) [m].
        base: position of joint 1 in the X-Y plane, shape (2,) [m].
        elbow: +1 for the branch theta_2 > 0, -1 for theta_2 < 0.
    """

    l1: float
    l2: float
    base: np.ndarray
    elbow: int = 1

    def forward(self, q) -> np.ndarray:
        """x = f(q), the end-effector position."""
        c1, s1 = np.cos(q[0]), np.sin(q[0])
        c12, s12 = np.cos(q[0] + q[1]), np.sin(q[0] + q[1])
        return self.base + np.array(
            [self.l1 * c1 + self.l2 * c12, self.l1 * s1 + self.l2 * s12]
        )

    def jacobian(self, q) -> np.ndarray:
        """J(q) = df/dq, shape (2, 2)."""
        s1, c1 = np.sin(q[0]), np.cos(q[0])
        s12, c12 = np.sin(q[0] + q[1]), np.cos(q[0] + q[1])
        return np.array(
            [
                [-self.l1 * s1 - self.l2 * s12, -self.l2 * s12],
                [self.l1 * c1 + self.l2 * c12, self.l2 * c12],
            ]
        )

    def jacobian_dot(self, q, qdot) -> np.ndarray:
        """dJ/dt along qdot, shape (2, 2)."""
        s1, c1 = np.sin(q[0]), np.cos(q[0])
        s12, c12 = np.sin(q[0] + q[1]), np.cos(q[0] + q[1])
        w1, w12 = qdot[0], qdot[0] + qdot[1]
        return np.array(
            [
                [-self.l1 * c1 * w1 - self.l2 * c12 * w12, -self.l2 * c12 * w12],
                [-self.l1 * s1 * w1 - self.l2 * s12 * w12, -self.l2 * s12 * w12],
            ]
        )

    def reach_cosine(self, p):
        """cos(theta_2) needed to reach p; |value| < 1 where f^-1 is smooth."""
        d = p - self.base
        return (d @ d - self.l1**2 - self.l2**2) / (2.0 * self.l1 * self.l2)

    def inverse(self, p, reference_angle=None) -> np.ndarray:
        """q = f^-1(p) on the chosen elbow branch.

        Args:
            p: end-effector position, shape (2,).
            reference_angle: a direction (angle about the base) from which the
                bearing of p is measured, so that theta_1 stays continuous
                along a path that does not wind around the base. None measures
                it from +X (theta_1 in (-pi, pi]).

        Raises:
            ValueError: p is out of reach or on the singular (fully stretched
                or folded) configuration, where f is not a diffeomorphism.
        """
        c2 = self.reach_cosine(p)
        if not -1.0 < c2 < 1.0:
            raise ValueError(
                f"the point {np.asarray(p, dtype=float).round(6).tolist()} is "
                "out of reach of the arm or on its singular configuration"
            )
        theta2 = self.elbow * dmath.acos(c2)
        d = p - self.base
        if reference_angle is None:
            bearing = dmath.atan2(d[1], d[0])
        else:
            cr, sr = np.cos(reference_angle), np.sin(reference_angle)
            bearing = reference_angle + dmath.atan2(
                cr * d[1] - sr * d[0], cr * d[0] + sr * d[1]
            )
        theta1 = bearing - dmath.atan2(
            self.l2 * np.sin(theta2), self.l1 + self.l2 * np.cos(theta2)
        )
        return np.array([theta1, theta2])

    @staticmethod
    def from_plant(
        plant: MultibodyPlant, end_effector_frame: Frame, elbow: int = 1
    ) -> "TwoLinkKinematics":
        """Reads l1, l2 and the base position off a planar two-link plant.

        Raises:
            ValueError: the plant is not a two-joint arm whose links lie along
                +X at q = 0 in the X-Y plane (the convention of Example 1).
        """
        if plant.num_positions() != 2 or plant.num_velocities() != 2:
            raise ValueError(
                "the closed-form inverse kinematics needs a two-joint planar arm, "
                f"got {plant.num_positions()} positions"
            )
        context = plant.CreateDefaultContext()
        plant.SetPositions(context, np.zeros(2))
        world = plant.world_frame()
        joints = [
            plant.get_joint(index)
            for index in plant.GetJointIndices()
            if plant.get_joint(index).num_positions() == 1
        ]
        joints.sort(key=lambda joint: joint.position_start())
        points = [
            plant.CalcPointsPositions(
                context, joint.frame_on_child(), np.zeros(3), world
            ).ravel()
            for joint in joints
        ]
        points.append(
            plant.CalcPointsPositions(
                context, end_effector_frame, np.zeros(3), world
            ).ravel()
        )
        points = np.array(points)
        segments = np.diff(points, axis=0)
        if np.any(np.abs(segments[:, 1:]) > 1e-9) or np.any(segments[:, 0] <= 0.0):
            raise ValueError(
                "the arm's links must lie along +X at q = 0 in the X-Y plane, as in "
                "the paper's Example 1"
            )
        return TwoLinkKinematics(
            l1=float(segments[0, 0]),
            l2=float(segments[1, 0]),
            base=points[0, :2].copy(),
            elbow=elbow,
        )


class CirclePath(ReferencePath):
    """A circle traced by the end effector, as a joint-space path (Section 5).

    counterclockwise: phi_x(r) = c + R [cos r,  sin r]
    clockwise:        phi_x(r) = c + R [cos r, -sin r]
    In both cases r increases along the path and v(r) > 0.
    """

    def __init__(
        self,
        *,
        center,
        radius: float,
        kinematics: TwoLinkKinematics,
        direction: str = "counterclockwise",
        speed: float = 0.5,
        speed_law: str = "task",
    ):
        """
        Args:
            center: circle centre c in the X-Y plane [m].
            radius: circle radius R [m].
            kinematics: the arm's closed-form kinematics and elbow branch.
            direction: "counterclockwise" or "clockwise".
            speed: the assigned speed v_d (m/s for "task", rad/s for "joint").
            speed_law: "task" or "joint" (see the module docstring).
        """
        if direction not in ("counterclockwise", "clockwise"):
            raise ValueError(
                f"direction must be counterclockwise or clockwise, got {direction!r}"
            )
        if speed_law not in ("task", "joint"):
            raise ValueError(f"speed_law must be task or joint, got {speed_law!r}")
        self.center = np.asarray(center, dtype=float)
        self.radius = float(radius)
        self.kinematics = kinematics
        self.direction = direction
        self.speed = float(speed)
        self.speed_law = speed_law
        self._sense = 1.0 if direction == "counterclockwise" else -1.0
        offset = self.center - kinematics.base
        self._reference_angle = float(np.arctan2(offset[1], offset[0]))
        self._reference_cos = float(np.cos(self._reference_angle))
        self._reference_sin = float(np.sin(self._reference_angle))
        # _two_link_circle_point's arguments after r
        self._point_constants = (
            float(self.center[0] - kinematics.base[0]),
            float(self.center[1] - kinematics.base[1]),
            self.radius,
            self._sense,
            float(kinematics.l1),
            float(kinematics.l2),
            float(kinematics.elbow),
            self._reference_angle,
            self._reference_cos,
            self._reference_sin,
            speed_law == "task",
            self.speed,
        )

    @property
    def num_positions(self) -> int:
        return 2

    @property
    def period(self) -> float:
        return 2.0 * np.pi

    def task_space(self, r):
        """(phi_x, phi_x', phi_x'') at r, each shape (2,)."""
        c, s = np.cos(r), np.sin(r)
        radius, sense = self.radius, self._sense
        phi_x = self.center + radius * np.array([c, sense * s])
        dphi_x = radius * np.array([-s, sense * c])
        ddphi_x = radius * np.array([-c, -sense * s])
        return phi_x, dphi_x, ddphi_x

    def evaluate(self, r) -> PathPoint:
        if isinstance(r, float):  # including numpy.float64
            return self._evaluate_float(float(r))
        phi_x, dphi_x, ddphi_x = self.task_space(r)
        kin = self.kinematics
        phi = kin.inverse(phi_x, self._reference_angle)
        jacobian = kin.jacobian(phi)
        dphi = _solve2(jacobian, dphi_x)
        ddphi = _solve2(jacobian, ddphi_x - kin.jacobian_dot(phi, dphi) @ dphi)
        if self.speed_law == "task":
            tangent, curvature = dphi_x, ddphi_x
        else:
            tangent, curvature = dphi, ddphi
        norm2 = tangent @ tangent
        norm = np.sqrt(norm2)
        v = self.speed / norm
        dv = -self.speed * (tangent @ curvature) / (norm2 * norm)
        return PathPoint(phi=phi, dphi=dphi, ddphi=ddphi, v=v, dv=dv)

    def _evaluate_float(self, r: float) -> PathPoint:
        """evaluate() for a float r: _two_link_circle_point, compiled."""
        ok, phi, dphi, ddphi, v, dv = _two_link_circle_point(r, *self._point_constants)
        if not ok:
            task_point = self.task_space(r)[0]
            # The ValueError of the numpy inverse, which names the point; a
            # point the kernel refuses and the numpy inverse (rounded
            # differently) accepts is out of reach all the same.
            self.kinematics.inverse(task_point, self._reference_angle)
            raise ValueError(
                f"the path point {task_point.tolist()} at r = {r} is at the "
                "edge of the arm's reach"
            )
        return PathPoint(phi=phi, dphi=dphi, ddphi=ddphi, v=v, dv=dv)


@float_kernel.compiled
def table_point(r, c):
    """TaskSpacePath.evaluate for a float r from table_constants' array c:
    (ok, phi, phi', phi'', v, v'), ok False outside an open path's domain.
    The same operations in the same order as evaluate (the quintic Hermite
    is the same compiled function), the speed terms' sums as loops."""
    start, step, period, speed, task_law = c[0], c[1], c[2], c[3], c[4] != 0.0
    rows, n, d = int(c[5]), int(c[6]), int(c[7])
    o = 8
    winding = c[o : o + n]
    o += n
    a, b = c[o : o + d], c[o + d : o + 2 * d]
    o += 2 * d
    table_r = c[o : o + rows]
    o += rows
    size = rows * n
    phi_table = c[o : o + size].reshape(rows, n)
    dphi_table = c[o + size : o + 2 * size].reshape(rows, n)
    ddphi_table = c[o + 2 * size : o + 3 * size].reshape(rows, n)
    nothing = np.zeros(n)
    lap = 0.0
    if not np.isnan(period):
        lap = math.floor((r - start) / period)
    elif not table_r[0] <= r <= table_r[rows - 1]:
        return False, nothing, nothing, nothing, 0.0, 0.0
    s = r - lap * period if lap != 0.0 else r
    shift = lap * period if lap != 0.0 else 0.0
    j = int(((r - shift) - start) // step)
    j = min(max(j, 0), rows - 2)
    u = (s - table_r[j]) / step
    phi, dphi, ddphi = _quintic_hermite(u, step, phi_table, dphi_table, ddphi_table, j)
    if lap != 0.0:
        phi = phi + lap * winding
    if task_law:
        cos_r, sin_r = math.cos(r), math.sin(r)
        tangent, curvature = np.empty(d), np.empty(d)
        for i in range(d):
            tangent[i] = b[i] * cos_r - a[i] * sin_r
            curvature[i] = -a[i] * cos_r - b[i] * sin_r
    else:
        tangent, curvature = dphi, ddphi
    norm2, along = 0.0, 0.0
    for i in range(tangent.size):
        norm2 += tangent[i] * tangent[i]
        along += tangent[i] * curvature[i]
    norm = math.sqrt(norm2)
    return True, phi, dphi, ddphi, speed / norm, -speed * along / (norm2 * norm)


@float_kernel.compiled
def _two_link_circle_point(
    r, center_x, center_y, radius, sense, l1, l2, elbow, a, ca, sa, task_law, speed
):
    """CirclePath.evaluate for a float r, written out on the components.

    Line by line the formulas of task_space, TwoLinkKinematics.inverse,
    jacobian and jacobian_dot, and _solve2; (center_x, center_y) is the
    circle's centre relative to the base. ok is False where the circle
    point is out of the arm's reach.
    """
    cos_r, sin_r = math.cos(r), math.sin(r)
    # (x, y) = phi_x - base, phi_x' and phi_x''
    x = center_x + radius * cos_r
    y = center_y + radius * sense * sin_r
    dx, dy = -radius * sin_r, radius * sense * cos_r
    ddx, ddy = -radius * cos_r, -radius * sense * sin_r
    # phi = f^-1(phi_x), with the bearing measured from the reference angle
    c2 = (x * x + y * y - l1**2 - l2**2) / (2.0 * l1 * l2)
    phi, dphi, ddphi = np.zeros(2), np.zeros(2), np.zeros(2)
    if not -1.0 < c2 < 1.0:
        return False, phi, dphi, ddphi, 0.0, 0.0
    theta2 = elbow * math.acos(c2)
    bearing = a + math.atan2(ca * y - sa * x, ca * x + sa * y)
    theta1 = bearing - math.atan2(l2 * math.sin(theta2), l1 + l2 * math.cos(theta2))
    # J(phi) and phi' = J^-1 phi_x'
    c1, s1 = math.cos(theta1), math.sin(theta1)
    c12, s12 = math.cos(theta1 + theta2), math.sin(theta1 + theta2)
    j00, j01 = -l1 * s1 - l2 * s12, -l2 * s12
    j10, j11 = l1 * c1 + l2 * c12, l2 * c12
    det = j00 * j11 - j01 * j10
    dphi1 = (j11 * dx - j01 * dy) / det
    dphi2 = (j00 * dy - j10 * dx) / det
    # phi'' = J^-1 (phi_x'' - Jdot(phi, phi') phi')
    w1, w12 = dphi1, dphi1 + dphi2
    jd00 = -l1 * c1 * w1 - l2 * c12 * w12
    jd01 = -l2 * c12 * w12
    jd10 = -l1 * s1 * w1 - l2 * s12 * w12
    jd11 = -l2 * s12 * w12
    bx = ddx - (jd00 * dphi1 + jd01 * dphi2)
    by = ddy - (jd10 * dphi1 + jd11 * dphi2)
    ddphi1 = (j11 * bx - j01 * by) / det
    ddphi2 = (j00 * by - j10 * bx) / det
    if task_law:
        tx, ty, cx, cy = dx, dy, ddx, ddy
    else:
        tx, ty, cx, cy = dphi1, dphi2, ddphi1, ddphi2
    norm2 = tx * tx + ty * ty
    norm = math.sqrt(norm2)
    phi[0], phi[1] = theta1, theta2
    dphi[0], dphi[1] = dphi1, dphi2
    ddphi[0], ddphi[1] = ddphi1, ddphi2
    return (
        True,
        phi,
        dphi,
        ddphi,
        speed / norm,
        -speed * (tx * cx + ty * cy) / (norm2 * norm),
    )


def _solve2(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a^-1 b for a 2x2 a, for float or AutoDiffXd entries."""
    det = a[0, 0] * a[1, 1] - a[0, 1] * a[1, 0]
    return np.array(
        [
            (a[1, 1] * b[0] - a[0, 1] * b[1]) / det,
            (a[0, 0] * b[1] - a[1, 0] * b[0]) / det,
        ]
    )


def _speed_terms(speed: float, tangent, curvature):
    """v = v_d / ||t|| and dv/dr = -v_d (t . c) / ||t||^3 for a tangent t = dy/dr
    and its derivative c = d^2y/dr^2 (y = phi_x for the task law, phi for the
    joint law)."""
    norm2 = tangent.dot(tangent)
    norm = np.sqrt(norm2)
    return speed / norm, -speed * tangent.dot(curvature) / (norm2 * norm)


def _solve(a, b):
    """a^-1 b for a small square a, float or AutoDiffXd (Cramer's rule to 3x3)."""
    if a.dtype == np.float64 and b.dtype == np.float64:
        return np.linalg.solve(a, b)
    n = a.shape[0]
    if n == 2:
        return _solve2(a, b)
    if n == 1:
        return np.array([b[0] / a[0, 0]])
    if n != 3:
        raise ValueError(f"AutoDiffXd paths support up to 3 joints, got {n}")
    det = a[0].dot(np.cross(a[1], a[2]))
    columns = []
    for j in range(3):
        replaced = np.array(a, dtype=object)
        replaced[:, j] = b
        columns.append(replaced[0].dot(np.cross(replaced[1], replaced[2])) / det)
    return np.array(columns)


class _CurvePath(ReferencePath):
    """A path defined by a curve in r: its size and period are the curve's."""

    curve = None

    @property
    def num_positions(self) -> int:
        return self.curve.dimension

    @property
    def period(self) -> float | None:
        return self.curve.period


class JointSpacePath(_CurvePath):
    """A path given directly in joint space: phi(r) is a curve in R^n.

    `joint_waypoints` is a closed C^2 spline through joint positions; any
    Drake Trajectory of n rows serves too (systems.task_curves). No inverse
    kinematics: phi, phi' and phi'' are the curve's own. The task speed law
    needs the forward kinematics: phi_x' = J phi', phi_x'' = J phi'' +
    Jdot(phi, phi') phi'.
    """

    def __init__(
        self, *, curve, speed: float, speed_law: str = "task", kinematics=None
    ):
        """
        Args:
            curve: a systems.task_curves.Curve of dimension n (joint space).
            speed: v_d (m/s for "task", rad/s or m/s per joint for "joint").
            speed_law: "task" or "joint".
            kinematics: the model's PlantKinematics, needed for speed_law "task".
        """
        if speed_law not in ("task", "joint"):
            raise ValueError(f"speed_law must be task or joint, got {speed_law!r}")
        if speed_law == "task" and kinematics is None:
            raise ValueError("the task speed law needs the model's kinematics")
        self.curve = curve
        self.speed = float(speed)
        self.speed_law = speed_law
        self.kinematics = kinematics

    def evaluate(self, r) -> PathPoint:
        phi, dphi, ddphi = self.curve.evaluate(r)
        if self.speed_law == "task":
            kin = self.kinematics
            _, J = kin.forward_and_jacobian(phi)
            tangent = J.dot(dphi)
            curvature = J.dot(ddphi) + kin.jacobian_dot_times(phi, dphi)
        else:
            tangent, curvature = dphi, ddphi
        v, dv = _speed_terms(self.speed, tangent, curvature)
        return PathPoint(phi=phi, dphi=dphi, ddphi=ddphi, v=v, dv=dv)


class TaskSpacePath(_CurvePath):
    """A task-space curve phi_x(r) mapped to joint space by Newton's method.

    At table points r_j, phi(r_j) solves f(phi) = phi_x(r_j) on one branch,
    continued along r from a start `guess` at r = 0, and, exactly as for
    the closed form,

        phi'  = J^-1 phi_x'
        phi'' = J^-1 (phi_x'' - Jdot(phi, phi') phi').

    The branch is tabulated once (`samples` points per lap, Newton from the
    previous point plus phi' h, with phi' and phi'' from the formulas above
    at every point). Between table points phi is the quintic Hermite
    interpolation of (phi, phi', phi''), a C^2 joint-space path whose own
    derivatives are phi' and phi'', so (20) holds exactly along it; it
    costs no kinematics at run time. Its task-space deviation
    |f(phi(r)) - phi_x(r)| is measured at every interval's midpoint, where
    the interpolation error h^6 phi^(6) u^3 (1 - u)^3 / 6! peaks, and the
    table is refined until it is at most TABLE_DEVIATION
    (``max_task_deviation`` holds the measured value, typically 1e-13 m).

    A closed curve's branch must close up to whole turns of revolute joints:
    phi(r + 2 pi) = phi(r) + w with w a multiple of 2 pi on every angle and 0
    on every prismatic coordinate (a path around the base winds the first
    joint once per lap).
    """

    _BRANCH = "inverse-kinematics branch"
    _UNIT = "m"

    TABLE_DEVIATION = 1e-7
    """Largest task-space deviation of the interpolated branch [m], a tenth
    of the 1e-6 m the paths' contract allows (midpoints sample the maximum
    of each interval's error, not its exact peak)."""

    def __init__(
        self,
        *,
        curve,
        kinematics,
        guess,
        speed: float,
        speed_law: str = "task",
        samples: int = 720,
    ):
        """
        Args:
            curve: a systems.task_curves.Curve in task space (dimension d).
            kinematics: a systems.kinematics.PlantKinematics with d positions.
            guess: joint positions near phi(curve start), shape (d,).
            speed: v_d.
            speed_law: "task" or "joint".
            samples: table points per lap (or over an open curve's domain).

        Raises:
            systems.kinematics.IKError: Newton's method fails somewhere on the
                curve, the branch jumps, or a closed curve's branch does not
                close; the message says at which r.
        """
        if speed_law not in ("task", "joint"):
            raise ValueError(f"speed_law must be task or joint, got {speed_law!r}")
        self._check_sizes(curve, kinematics)
        self.curve = curve
        self.kinematics = kinematics
        self.speed = float(speed)
        self.speed_law = speed_law
        from systems.kinematics import IKError

        guess = np.asarray(guess, dtype=float)
        while True:
            self._tabulate(guess, samples)
            deviation = self._largest_midpoint_deviation()
            if deviation <= self.TABLE_DEVIATION:
                break
            if samples >= 64 * 720:
                raise IKError(
                    f"the {self._BRANCH} cannot be tabulated to "
                    f"{self.TABLE_DEVIATION:g} {self._UNIT}: with {samples} points "
                    f"per lap it deviates {deviation:.3g} {self._UNIT} from the path"
                )
            samples *= 2

    @staticmethod
    def _check_sizes(curve, kinematics) -> None:
        if curve.dimension != kinematics.num_positions:
            raise ValueError(
                f"the curve has {curve.dimension} coordinates but the model has "
                f"{kinematics.num_positions} joints"
            )

    @property
    def winding(self) -> np.ndarray:
        """w = phi(r + period) - phi(r): whole turns per lap, shape (d,)."""
        return self._winding.copy()

    @property
    def table(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(r_j, phi(r_j), phi'(r_j), phi''(r_j)) of the tabulated branch."""
        return self._r.copy(), self._phi.copy(), self._dphi.copy(), self._ddphi.copy()

    def table_constants(self) -> np.ndarray | None:
        """evaluate()'s data as one array for :func:`table_point` (the
        controller's compiled stage), or None where evaluate needs Python
        (a subclass's own evaluate, or the task speed law on a curve other
        than a circle)."""
        from systems.task_curves import CircleCurve

        if type(self).evaluate is not TaskSpacePath.evaluate:
            return None
        task_law = self.speed_law == "task"
        if task_law and type(self.curve) is not CircleCurve:
            return None
        rows, n = self._phi.shape
        d = self.curve.dimension
        a = self.curve._a if task_law else np.zeros(d)
        b = self.curve._b if task_law else np.zeros(d)
        period = math.nan if self.period is None else float(self.period)
        header = [self._start, self._step, period, self.speed, float(task_law)]
        return np.concatenate(
            [
                header,
                [rows, n, d],
                self._winding,
                a,
                b,
                self._r,
                self._phi.ravel(),
                self._dphi.ravel(),
                self._ddphi.ravel(),
            ]
        ).astype(float)

    def _solve_at(self, r: float, guess: np.ndarray) -> np.ndarray:
        from systems.kinematics import IKError

        x = self.curve.evaluate(r)[0]
        try:
            return self.kinematics.inverse(x, guess)
        except IKError as error:
            raise IKError(
                f"the inverse kinematics fails at r = {r:.4f} on the path: {error}"
            ) from None

    def _derivative(self, q, r: float) -> np.ndarray:
        _, dx, _ = self.curve.evaluate(r)
        return np.linalg.solve(self.kinematics.jacobian(q), dx)

    def _second_derivative(self, q, dq, r: float) -> np.ndarray:
        """phi'' = J^-1 (phi_x'' - Jdot(phi, phi') phi') at a branch point."""
        _, _, ddx = self.curve.evaluate(r)
        kin = self.kinematics
        return np.linalg.solve(kin.jacobian(q), ddx - kin.jacobian_dot_times(q, dq))

    def _continue(self, r_a: float, q_a, dq_a, r_b: float):
        """(phi, phi') at r_b, continued from (q_a, dq_a) at r_a on the branch.

        Newton from the predictor q + h phi' must correct by less than a
        quarter of the step (h^2 |phi''| / 2 <= |h phi'| / 4); otherwise the
        step is halved, so a stretch of high curvature near a singularity is
        crossed in small steps and Newton cannot jump to another branch.
        """
        from systems.kinematics import IKError

        r, q, dq = r_a, q_a, dq_a
        h = r_b - r_a
        while r < r_b:
            h = min(h, r_b - r)
            predicted = q + h * dq
            q_next = self._solve_at(r + h, predicted)
            jump = np.linalg.norm(q_next - predicted)
            if jump > max(0.25 * h * np.linalg.norm(dq), 1e-9):
                h *= 0.5
                if h < 1e-7 * (r_b - r_a):
                    raise IKError(
                        f"the {self._BRANCH} cannot be continued past r = "
                        f"{r:.4f} on the path (a singular configuration)"
                    )
                continue
            r, q = r + h, q_next
            dq = self._derivative(q, r)
            h *= 2.0
        return q, dq

    def _tabulate(self, guess: np.ndarray, samples: int) -> None:
        from systems.kinematics import IKError

        start, end = self.curve.domain
        self._start, self._step = start, (end - start) / samples
        h = self._step
        r = self._start + h * np.arange(samples + 1)
        r[-1] = end  # exactly: start + h * samples can round past either side
        phi = np.empty((samples + 1, guess.size))
        dphi = np.empty_like(phi)
        phi[0] = self._solve_at(r[0], guess)
        dphi[0] = self._derivative(phi[0], r[0])
        for j in range(samples):
            phi[j + 1], dphi[j + 1] = self._continue(r[j], phi[j], dphi[j], r[j + 1])
        winding = np.zeros(guess.size)
        if self.period is not None:
            offset = phi[-1] - phi[0]
            angular = self.kinematics.angular
            turns = np.where(angular, np.round(offset / (2.0 * np.pi)), 0.0)
            winding = turns * 2.0 * np.pi
            if np.max(np.abs(offset - winding)) > 1e-6:
                raise IKError(
                    f"the {self._BRANCH} does not close: after one lap "
                    f"phi changes by {np.round(offset, 6).tolist()}, which is not "
                    "a whole number of turns of the revolute joints (and zero on "
                    "the prismatic ones)"
                )
            # The last row is the first one a lap later: store it exactly so.
            phi[-1], dphi[-1] = phi[0] + winding, dphi[0]
        ddphi = np.array(
            [
                self._second_derivative(q, dq, rj)
                for q, dq, rj in zip(phi, dphi, r, strict=True)
            ]
        )
        if self.period is not None:
            ddphi[-1] = ddphi[0]
        self._r, self._phi, self._dphi, self._ddphi = r, phi, dphi, ddphi
        self._winding = winding

    def _largest_midpoint_deviation(self) -> float:
        """max_j |f(phi(r_j + h/2)) - phi_x(r_j + h/2)| over the table [m]."""
        kin = self.kinematics
        deviations = [
            np.linalg.norm(
                kin.forward(self.evaluate(float(r)).phi) - self.curve.evaluate(r)[0]
            )
            for r in self._r[:-1] + 0.5 * self._step
        ]
        self.max_task_deviation = float(max(deviations))
        return self.max_task_deviation

    def evaluate(self, r) -> PathPoint:
        is_float = isinstance(r, float)
        value = r if is_float else float(r.value())
        # r = s + lap * period with s in the table's domain
        lap = 0.0
        if self.period is not None:
            lap = math.floor((value - self._start) / self.period)
        elif not self._r[0] <= value <= self._r[-1]:
            raise ValueError(
                f"r = {value} is outside the path's domain "
                f"[{self._r[0]}, {self._r[-1]}]"
            )
        s = r - lap * self.period if lap else r
        j = int(((value - lap * (self.period or 0.0)) - self._start) // self._step)
        j = min(max(j, 0), len(self._r) - 2)
        u = (s - self._r[j]) / self._step
        interpolate = _quintic_hermite if is_float else _quintic_hermite_any
        phi, dphi, ddphi = interpolate(
            u, self._step, self._phi, self._dphi, self._ddphi, j
        )
        if lap:
            phi = phi + lap * self._winding
        if self.speed_law == "task":
            _, dx, ddx = self.curve.evaluate(r)
            v, dv = _speed_terms(self.speed, dx, ddx)
        else:
            v, dv = _speed_terms(self.speed, dphi, ddphi)
        return PathPoint(phi=phi, dphi=dphi, ddphi=ddphi, v=v, dv=dv)


def _quintic_hermite_any(u, h, phi, dphi, ddphi, j):
    """The quintic Hermite interpolation of a table between rows j and j + 1.

    At u = (r - r_j) / h in [0, 1], the polynomial that matches phi, phi'
    and phi'' at both rows; returns it and its first two derivatives in r.
    For float or AutoDiffXd u (float tables).
    """
    u2 = u * u
    u3 = u2 * u
    u4 = u3 * u
    u5 = u4 * u
    p0, p1 = phi[j], phi[j + 1]
    d0, d1 = h * dphi[j], h * dphi[j + 1]
    a0, a1 = h * h * ddphi[j], h * h * ddphi[j + 1]
    value = (
        (1.0 - 10.0 * u3 + 15.0 * u4 - 6.0 * u5) * p0
        + (u - 6.0 * u3 + 8.0 * u4 - 3.0 * u5) * d0
        + (0.5 * u2 - 1.5 * u3 + 1.5 * u4 - 0.5 * u5) * a0
        + (0.5 * u3 - u4 + 0.5 * u5) * a1
        + (-4.0 * u3 + 7.0 * u4 - 3.0 * u5) * d1
        + (10.0 * u3 - 15.0 * u4 + 6.0 * u5) * p1
    )
    slope = (
        (-30.0 * u2 + 60.0 * u3 - 30.0 * u4) * p0
        + (1.0 - 18.0 * u2 + 32.0 * u3 - 15.0 * u4) * d0
        + (u - 4.5 * u2 + 6.0 * u3 - 2.5 * u4) * a0
        + (1.5 * u2 - 4.0 * u3 + 2.5 * u4) * a1
        + (-12.0 * u2 + 28.0 * u3 - 15.0 * u4) * d1
        + (30.0 * u2 - 60.0 * u3 + 30.0 * u4) * p1
    ) / h
    curvature = (
        (-60.0 * u + 180.0 * u2 - 120.0 * u3) * p0
        + (-36.0 * u + 96.0 * u2 - 60.0 * u3) * d0
        + (1.0 - 9.0 * u + 18.0 * u2 - 10.0 * u3) * a0
        + (3.0 * u - 12.0 * u2 + 10.0 * u3) * a1
        + (-24.0 * u + 84.0 * u2 - 60.0 * u3) * d1
        + (60.0 * u - 180.0 * u2 + 120.0 * u3) * p1
    ) / (h * h)
    return value, slope, curvature


_quintic_hermite = float_kernel.compiled(_quintic_hermite_any)


def minimize_over_r(
    function, grid: np.ndarray, *, iterations: int = 60, values=None, least=None
):
    """(r, function(r)) at the least of `function` over a path parameter.

    The least value on `grid` (evenly spaced), refined by golden-section
    search between its two neighbours; the grid point is kept if the search
    does not improve on it. `values`, when given, are function(grid),
    computed by the caller (at once, where that is cheaper); `least`, when
    given instead, is (i, function(grid[i])) for the first grid index i
    where function(grid) is least, found by the caller without every value.
    """
    if least is not None:
        i, least_value = int(least[0]), least[1]
    else:
        if values is None:
            values = [function(float(r)) for r in grid]
        values = list(values)
        i = int(np.argmin(values))
        least_value = values[i]
    step = grid[1] - grid[0]
    lo, hi = grid[i] - step, grid[i] + step
    golden = (math.sqrt(5.0) - 1.0) / 2.0
    for _ in range(iterations):
        a, b = hi - golden * (hi - lo), lo + golden * (hi - lo)
        if function(a) < function(b):
            hi = b
        else:
            lo = a
    best = 0.5 * (lo + hi)
    value = function(best)
    if value <= least_value:
        return float(best), value
    return float(grid[i]), least_value


class PostureTaskPath(TaskSpacePath):
    """A task-space curve phi_x(r) for an arm with nq > d joints: phi(r) is
    the posture rule's solution (systems.posture), continued along r from
    a seed at the curve's start.

    The table, its quintic Hermite interpolation, the continuation and the
    closing test are TaskSpacePath's; phi' and phi'' at the table points
    come from the differentiated KKT system instead of J^-1, and every point
    is checked to be a regular minimum of the rule (no saddle, J and the KKT
    matrix regular). The table is refined until the interpolated phi at
    every interval's midpoint is within TABLE_DEVIATION of the rule's
    solution there (``max_joint_deviation``, max over the joints, in rad or
    m), and ``max_task_deviation`` is measured as for TaskSpacePath.
    """

    _BRANCH = "posture rule's branch"
    _UNIT = "rad"

    TABLE_DEVIATION = 1e-7
    """Largest deviation of the interpolated phi from the rule's solution at
    the midpoints [rad or m], a tenth of the 1e-6 the paths' contract
    allows."""

    def __init__(self, *, curve, kinematics, guess, rule, **kwargs):
        """
        Args:
            curve, kinematics, guess, speed, speed_law, samples: as
                TaskSpacePath, with kinematics of nq >= d joints.
            rule: the systems.posture.PostureRule (rest posture, weights).

        Raises:
            systems.kinematics.IKError: the rule fails somewhere on the
                curve (no convergence, a singular J or KKT matrix, a saddle),
                the branch jumps, or it does not close; the message says at
                which r.
        """
        from systems.posture import PostureSolver

        self.solver = PostureSolver(kinematics, rule)
        # phi'' at the table's points, found with their phi' (one KKT matrix
        # for both), keyed by (phi bytes, r), until the table asks for it.
        self._pending_second = {}
        super().__init__(curve=curve, kinematics=kinematics, guess=guess, **kwargs)
        self._pending_second.clear()

    @property
    def num_positions(self) -> int:
        """nq, the model's joints (more than the curve's d coordinates)."""
        return self.kinematics.num_positions

    @staticmethod
    def _check_sizes(curve, kinematics) -> None:
        if curve.dimension != kinematics.dimension:
            raise ValueError(
                f"the curve has {curve.dimension} coordinates but the task point "
                f"has {kinematics.dimension}"
            )

    def _solve_at(self, r: float, guess: np.ndarray) -> np.ndarray:
        from systems.kinematics import IKError

        x = self.curve.evaluate(r)[0]
        try:
            return self.solver.solve(x, guess)[0]
        except IKError as error:
            raise IKError(
                f"the posture rule fails at r = {r:.4f} on the path: {error}"
            ) from None

    def _derivative(self, q, r: float) -> np.ndarray:
        # The second derivative at the same point costs one more solve with
        # the same KKT matrix (and the third derivatives), so it is found
        # here and kept for _second_derivative: the same function of (q, r),
        # so the same bits as finding it there.
        _, dx, ddx = self.curve.evaluate(r)
        dq, _, ddq, _ = self.solver.derivatives(q, dx, ddx)
        self._pending_second[(np.asarray(q, dtype=float).tobytes(), r)] = ddq
        return dq

    def _second_derivative(self, q, dq, r: float) -> np.ndarray:
        key = (np.asarray(q, dtype=float).tobytes(), r)
        kept = self._pending_second.pop(key, None)
        if kept is not None:
            return kept
        _, dx, ddx = self.curve.evaluate(r)
        return self.solver.derivatives(q, dx, ddx)[2]

    def _largest_midpoint_deviation(self) -> float:
        """max_j max_i |phi_i(r_j + h/2) - q_i*(r_j + h/2)| over the table,
        with q* the rule's solution, to second order in the deviation: the
        Newton step -K^-1 F from the interpolated phi and its least-squares
        multipliers [rad or m]."""
        joint, task = 0.0, 0.0
        solver = self.solver
        n = self.num_positions
        for r in self._r[:-1] + 0.5 * self._step:
            phi = self.evaluate(float(r)).phi
            x = self.curve.evaluate(r)[0]
            mu = solver.multipliers(phi)
            K = solver.kkt_matrix(phi, mu)[0]
            step = np.linalg.solve(K, -solver.kkt_residual(phi, mu, x))
            joint = max(joint, float(np.max(np.abs(step[:n]))))
            task = max(task, float(np.linalg.norm(self.kinematics.forward(phi) - x)))
        self.max_joint_deviation = joint
        self.max_task_deviation = task
        return joint
