"""Parametrised curves x(r) with their first, second and third derivatives in r.

A :class:`Curve` is a map r -> x(r) in R^d. It serves as the end effector's
path phi_x(r) in task space (d = 2 or 3, mapped to joint space by inverse
kinematics in ``reference_path.py``) or directly as a joint-space path phi(r);
a curve does not know which space it is in.

- :class:`CircleCurve`: a circle in the plane (d = 2) or in space (d = 3),
  with closed-form derivatives.
- :class:`PeriodicSplineCurve`: the closed C^2 cubic spline through N points.
- :class:`TrajectoryCurve`: any Drake ``Trajectory`` with a column-vector
  value (``PiecewisePolynomial``, ``BezierCurve``, ``BsplineTrajectory``, ...),
  open or periodic.

``evaluate(r)`` returns (x, dx/dr, d^2x/dr^2) for a float r or an AutoDiffXd r.
For an AutoDiffXd r the curve is evaluated at the value r0 and the chain rule
carries r's derivatives, d/dz x(r(z)) = x'(r0) dr/dz, and likewise for x' and
x'' (which needs x'''). The circle runs its formulas on AutoDiffXd directly;
the trajectories supply x''' through ``MakeDerivative(3)``.
"""

import abc
import math
import numbers

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.trajectories import PiecewisePolynomial, Trajectory

# A trajectory declared periodic must close in value, x' and x'' to this
# fraction of the largest magnitude of each over the trajectory.
_CLOSURE_TOLERANCE = 1e-9
# Evenly spaced times, both ends included, over which that magnitude is taken.
_CLOSURE_SAMPLES = 65
# A 3-D circle's normal closer than this (|X x n|) to X takes Y to build e1.
_PARALLEL_TOLERANCE = 1e-6


class Curve(abc.ABC):
    """A curve x(r) in R^d with its derivatives in r."""

    @property
    @abc.abstractmethod
    def dimension(self) -> int:
        """The number d of coordinates of x."""

    @property
    def period(self) -> float | None:
        """The period of x in r, or None for an open curve."""
        return None

    @property
    def domain(self) -> tuple[float, float]:
        """(start, end) of one period, or of the open curve."""
        if self.period is None:
            raise NotImplementedError(
                f"{type(self).__name__} is open and must define its domain"
            )
        return (0.0, self.period)

    @abc.abstractmethod
    def evaluate(self, r) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(x, dx/dr, d2x/dr2) at r, each shape (dimension,).

        Args:
            r: the curve parameter, a float or a pydrake AutoDiffXd.
        """

    def sample(self, count: int) -> np.ndarray:
        """Points x(r) at ``count`` evenly spaced r over ``domain``.

        The end of the domain is excluded for a periodic curve (it repeats the
        start) and included for an open one.

        Returns:
            Float array of shape (count, dimension).
        """
        if isinstance(count, bool) or not isinstance(count, numbers.Integral):
            raise ValueError(f"count must be an integer, got {count!r}")
        if count < 1:
            raise ValueError(f"count must be at least 1, got {count}")
        start, end = self.domain
        parameters = np.linspace(start, end, int(count), endpoint=self.period is None)
        return np.array(
            [self.evaluate(float(r))[0] for r in parameters], dtype=float
        ).reshape(int(count), self.dimension)

    def third_derivative(self, r) -> np.ndarray:
        """d3x/dr3 at a float r, shape (dimension,)."""
        raise NotImplementedError(
            f"{type(self).__name__} does not provide a third derivative"
        )


class CircleCurve(Curve):
    """A circle of radius R about c, in the plane or in space.

    phi_x(r) = c + R (cos r e1 + s sin r e2), r in [0, 2 pi), with s = +1 for
    counterclockwise and -1 for clockwise.

    2-D: e1 = X, e2 = Y, the same curve as ``CirclePath.task_space``:
    c + R [cos r, sin r] counterclockwise, c + R [cos r, -sin r] clockwise.

    3-D: with n = normal / |normal|, e1 = unit(X - (X.n) n) (Y in place of X
    when |X x n| < 1e-6) and e2 = n x e1, so (e1, e2, n) is right-handed and
    (x - c) x dx/dr = s R^2 n: counterclockwise turns about +n.

    Attributes:
        center: c, shape (dimension,).
        radius: R.
        normal: the unit normal n (3-D), or None (2-D).
        e1: the in-plane axis toward x(0), shape (dimension,).
        e2: the in-plane axis toward x(pi/2) counterclockwise, shape (dimension,).
        sense: s, +1.0 counterclockwise or -1.0 clockwise.
        direction: "counterclockwise" or "clockwise".
    """

    def __init__(
        self,
        *,
        center,
        radius: float,
        normal=None,
        direction: str = "counterclockwise",
    ):
        """
        Args:
            center: the centre c, 2 or 3 coordinates.
            radius: the radius R > 0.
            normal: the plane's normal (any nonzero length) for a 3-D circle;
                must be None for a 2-D circle.
            direction: "counterclockwise" or "clockwise" (about +Z in 2-D,
                about the normal in 3-D).
        """
        if direction not in ("counterclockwise", "clockwise"):
            raise ValueError(
                f"direction must be counterclockwise or clockwise, got {direction!r}"
            )
        center = np.array(center, dtype=float)
        if center.shape not in ((2,), (3,)):
            raise ValueError(
                f"center must have 2 or 3 coordinates, got shape {center.shape}"
            )
        if not np.all(np.isfinite(center)):
            raise ValueError(f"center must be finite, got {center.tolist()}")
        radius = float(radius)
        if not (math.isfinite(radius) and radius > 0.0):
            raise ValueError(f"radius must be positive and finite, got {radius}")
        if center.shape == (2,):
            if normal is not None:
                raise ValueError(
                    "a 2-D circle takes no normal (it turns about +Z), "
                    f"got normal={normal!r}"
                )
            unit_normal = None
            e1, e2 = np.array([1.0, 0.0]), np.array([0.0, 1.0])
        else:
            if normal is None:
                raise ValueError("a 3-D circle needs a normal, got None")
            unit_normal, e1, e2 = _plane_frame(normal)
        self.center = center
        self.radius = radius
        self.normal = unit_normal
        self.e1 = e1
        self.e2 = e2
        self.direction = direction
        self.sense = 1.0 if direction == "counterclockwise" else -1.0
        # x = c + a cos r + b sin r, with a = R e1 and b = s R e2.
        self._a = radius * e1
        self._b = self.sense * radius * e2
        self._terms = tuple(
            zip(center.tolist(), self._a.tolist(), self._b.tolist(), strict=True)
        )

    @property
    def dimension(self) -> int:
        return self.center.shape[0]

    @property
    def period(self) -> float:
        return 2.0 * math.pi

    def evaluate(self, r) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if isinstance(r, float) or isinstance(r, numbers.Real):  # float first: fast
            return self._evaluate_float(float(r))
        cos_r, sin_r = np.cos(r), np.sin(r)
        x = self.center + self._a * cos_r + self._b * sin_r
        dx = self._b * cos_r - self._a * sin_r
        ddx = -self._a * cos_r - self._b * sin_r
        return x, dx, ddx

    def _evaluate_float(self, r: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """evaluate() for a float r, with ``math`` on the components.

        The same sums as the general path, about three times faster than
        numpy's arithmetic on arrays of two or three entries; the controller
        evaluates the curve at every integrator stage.
        """
        cos_r, sin_r = math.cos(r), math.sin(r)
        x, dx, ddx = [], [], []
        for c, a, b in self._terms:
            x.append(c + a * cos_r + b * sin_r)
            dx.append(b * cos_r - a * sin_r)
            ddx.append(-a * cos_r - b * sin_r)
        return np.array(x), np.array(dx), np.array(ddx)

    def third_derivative(self, r) -> np.ndarray:
        return self._a * np.sin(r) - self._b * np.cos(r)


def _plane_frame(normal) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(n, e1, e2) of a 3-D circle's plane from its normal (see CircleCurve)."""
    normal = np.array(normal, dtype=float)
    if normal.shape != (3,):
        raise ValueError(f"normal must have 3 coordinates, got shape {normal.shape}")
    length = float(np.linalg.norm(normal))
    if not (math.isfinite(length) and length > 0.0):
        raise ValueError(f"normal must be nonzero and finite, got {normal.tolist()}")
    n = normal / length
    axis = np.array([1.0, 0.0, 0.0])
    if np.linalg.norm(np.cross(axis, n)) < _PARALLEL_TOLERANCE:
        axis = np.array([0.0, 1.0, 0.0])
    # X - (X.n) n = n x (X x n) for a unit n; the cross products avoid the
    # cancellation of the difference when n is close to X.
    e1 = np.cross(n, np.cross(axis, n))
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(n, e1)
    return n, e1, e2


class TrajectoryCurve(Curve):
    """A Drake trajectory as a curve, x(r) = trajectory.value(r).

    Open (``periodic=False``): the domain is [start_time, end_time] and r must
    lie in it. Periodic: the period is end_time - start_time and r maps to
    start + (r - start) mod period, for any real r; the trajectory must close
    in value, x' and x'' (to 1e-9 of the largest magnitude of each).

    Derivatives come from ``MakeDerivative(1)``, ``(2)`` and ``(3)``, made once
    at construction (PiecewisePolynomial, BezierCurve and BsplineTrajectory
    all support it in drake 1.51 and 1.58).

    Attributes:
        trajectory: a copy (``Clone()``) of the given trajectory.
    """

    def __init__(self, trajectory, *, periodic: bool):
        """
        Args:
            trajectory: a float ``pydrake.trajectories.Trajectory`` with
                rows() = dimension >= 1 and cols() = 1, a finite time span and
                derivatives (has_derivative()).
            periodic: whether the trajectory is one period of a closed curve.
        """
        if not isinstance(trajectory, Trajectory):
            raise ValueError(
                "trajectory must be a pydrake.trajectories.Trajectory, "
                f"got {type(trajectory).__name__}"
            )
        if not isinstance(periodic, bool):
            raise ValueError(f"periodic must be True or False, got {periodic!r}")
        rows, cols = trajectory.rows(), trajectory.cols()
        if rows < 1 or cols != 1:
            raise ValueError(
                "trajectory must have a column-vector value (rows() >= 1, "
                f"cols() == 1), got {rows} x {cols}"
            )
        start, end = float(trajectory.start_time()), float(trajectory.end_time())
        if not (math.isfinite(start) and math.isfinite(end) and start < end):
            raise ValueError(
                "trajectory must have a finite time span start_time < end_time, "
                f"got [{start}, {end}]"
            )
        if not trajectory.has_derivative():
            raise ValueError(
                f"trajectory ({type(trajectory).__name__}) must support "
                "derivatives, but has_derivative() is False"
            )
        self.trajectory = trajectory.Clone()
        self._dimension = rows
        self._start, self._end = start, end
        self._periodic = periodic
        self._derivative_trajectories = tuple(
            self.trajectory.MakeDerivative(order) for order in (1, 2, 3)
        )
        if periodic:
            self._check_closes()

    @property
    def dimension(self) -> int:
        return self._dimension

    @property
    def period(self) -> float | None:
        return self._end - self._start if self._periodic else None

    @property
    def domain(self) -> tuple[float, float]:
        return (self._start, self._end)

    def evaluate(self, r) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if isinstance(r, AutoDiffXd):
            t = self._time(r.value())
            x, dx, ddx = self._values(t)
            return _chain_rule(r, x, dx, ddx, self._column(3, t))
        return self._values(self._time(_as_float(r)))

    def third_derivative(self, r) -> np.ndarray:
        return self._column(3, self._time(_as_float(r)))

    def _time(self, r: float) -> float:
        """The trajectory time at which to evaluate the curve parameter r."""
        if self._periodic:
            return self._start + (r - self._start) % (self._end - self._start)
        if not self._start <= r <= self._end:
            raise ValueError(
                f"r = {r} is outside the curve's domain [{self._start}, {self._end}]"
            )
        return r

    def _column(self, order: int, t: float) -> np.ndarray:
        """The order-th derivative (0 to 3) of the trajectory at time t."""
        source = (
            self.trajectory if order == 0 else self._derivative_trajectories[order - 1]
        )
        return source.value(t)[:, 0]

    def _values(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self._column(0, t), self._column(1, t), self._column(2, t)

    def _check_closes(self) -> None:
        times = np.linspace(self._start, self._end, _CLOSURE_SAMPLES)
        names = ("value", "first derivative", "second derivative")
        for order, name in enumerate(names):
            at_start = self._column(order, self._start)
            at_end = self._column(order, self._end)
            gap = float(np.max(np.abs(at_end - at_start)))
            size = max(
                float(np.max(np.abs(self._column(order, float(t))))) for t in times
            )
            if gap > _CLOSURE_TOLERANCE * size:
                raise ValueError(
                    f"the periodic trajectory does not close: its {name} at "
                    f"end_time differs from that at start_time by {gap:.3g}, more "
                    f"than {_CLOSURE_TOLERANCE:g} of its largest magnitude "
                    f"{size:.3g}"
                )


class PeriodicSplineCurve(TrajectoryCurve):
    """The closed C^2 cubic spline through N >= 3 points.

    Point k sits at the break r_k = 2 pi k / N, and the curve returns to point
    0 at r_N = 2 pi with equal first and second derivatives (Drake's
    ``PiecewisePolynomial.CubicWithContinuousSecondDerivatives`` with
    ``periodic_end_condition=True``). It is evaluated at r mod 2 pi, so any
    real r is accepted.

    Attributes:
        points: the given points, shape (N, dimension).
        trajectory: the PiecewisePolynomial on [0, 2 pi].
    """

    def __init__(self, points):
        """
        Args:
            points: N >= 3 rows of `dimension` coordinates, each point once
                (the spline closes by itself), no two consecutive ones equal.
        """
        points = _waypoints(points)
        count = points.shape[0]
        breaks = 2.0 * math.pi * np.arange(count + 1) / count
        breaks[-1] = 2.0 * math.pi
        samples = np.vstack([points, points[:1]]).T
        spline = PiecewisePolynomial.CubicWithContinuousSecondDerivatives(
            breaks, samples, periodic_end_condition=True
        )
        super().__init__(spline, periodic=True)
        self.points = points


def _waypoints(points) -> np.ndarray:
    """The points of a PeriodicSplineCurve as an (N, d) array, checked."""
    try:
        rows = [np.array(row, dtype=float) for row in points]
    except (TypeError, ValueError) as error:
        raise ValueError(f"points must be rows of numbers ({error})") from None
    if len(rows) < 3:
        raise ValueError(f"a periodic spline needs at least 3 points, got {len(rows)}")
    if any(row.ndim != 1 or row.size == 0 for row in rows):
        raise ValueError("each point must be a non-empty row of coordinates")
    lengths = sorted({row.size for row in rows})
    if len(lengths) > 1:
        raise ValueError(
            f"all points must have the same number of coordinates, got {lengths}"
        )
    points = np.array(rows)
    if not np.all(np.isfinite(points)):
        raise ValueError("points must be finite")
    count = len(rows)
    for k in range(count):
        following = (k + 1) % count
        if np.array_equal(points[k], points[following]):
            hint = " (give each point once: the spline closes by itself)"
            raise ValueError(
                f"points {k} and {following} are equal, and consecutive points "
                f"of the spline must differ{hint if following == 0 else ''}"
            )
    return points


def _as_float(r) -> float:
    if not isinstance(r, numbers.Real):
        raise ValueError(f"r must be a float or an AutoDiffXd, got {type(r).__name__}")
    return float(r)


def _chain_rule(r: AutoDiffXd, x, dx, ddx, dddx):
    """(x, x', x'') as AutoDiffXd arrays carrying r's derivatives.

    d/dz x(r(z)) = x'(r0) dr/dz, d/dz x'(r(z)) = x''(r0) dr/dz and
    d/dz x''(r(z)) = x'''(r0) dr/dz.
    """
    gradient = r.derivatives()

    def carry(values, rates):
        return np.array(
            [
                AutoDiffXd(value, rate * gradient)
                for value, rate in zip(values, rates, strict=True)
            ],
            dtype=object,
        )

    return carry(x, dx), carry(dx, ddx), carry(ddx, dddx)
