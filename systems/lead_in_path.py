"""A lead-in: a joint-space path from where the robot stands onto its path.

Theorem 1 asks of the path only (as2) and (as3): phi keeps a distance
epsilon from the boundary of F, phi is C^2, and the assigned rate v is C^1
with 0 < iota_6 <= v <= iota_7. Nothing ties phi to the task at r(0), so the
path may begin at q(0) itself (PAPER_NOTES, "Reaching the path"):

    phi(r) = the lead-in        for r_start <= r < r_join,
    phi(r) = the scenario's path for r >= r_join,

with phi(r_start) = q(0). Then qbar(0) = 0, U(0) = 0 and g(0) = 0, the whole
energy budget k is left, and the plateau of U (kU near k, where (34) freezes
r) is never visited unless something pushes the robot there.

The lead-in is a quintic Hermite spline through waypoints w_0 = q(0), ...,
w_m = phi(r_join). At every knot it takes one value, one slope and one second
derivative from both sides, so it is C^2; at the last knot these are the
path's own phi(r_join), phi'(r_join) and phi''(r_join), so the whole phi is
C^2 across the join. Knots are spaced in r by the chords' lengths divided by
c = ||phi'(r_join)||, so that the lead-in's ||phi'|| is about c, the path's
own scale at the join (a spline whose slopes do not match its knot spacing
loops or overshoots).

Its rate law is the joint speed law v = s(r) / ||phi'(r)||, with a joint
speed s [rad/s] given at speed knots and interpolated by cubic Hermite
pieces (so s is C^1): the values come from diagrams/lead_in.py (a start at
a tenth of the cruise speed, since the robot is at rest at t = 0, slower
where the lead-in bends, and the path's own joint speed sigma(r) = v(r)
||phi'(r)|| at the join), the slopes are 0 except at the join, where it is
sigma'(r_join). At r_join, s = sigma and s' = sigma', and phi is C^2, so
v = s / ||phi'|| and v' take the path's values there: v is C^1 throughout.
The bounds iota_6 and iota_7 are checked where the lead-in is made
(diagrams/lead_in.py), with the clearance of every factor of Psi.
"""

from dataclasses import dataclass

import numpy as np

from systems.reference_path import PathPoint, ReferencePath, _quintic_hermite_any


@dataclass(frozen=True)
class LeadInSegment:
    """The lead-in spline and its rate law (module docstring).

    Attributes:
        knots: r at the waypoints, increasing, shape (m + 1,); knots[-1] is
            r_join and knots[0] is r(0).
        phi, dphi, ddphi: phi, phi' and phi'' at the knots, shape (m + 1, n).
        speed_knots: r at the speed knots, increasing, from knots[0] to
            knots[-1], shape (k,).
        speeds: the joint speed s [rad/s, or m/s for a prismatic joint] at
            them, > 0; the last is the path's sigma(r_join).
        speed_slopes: ds/dr at them (0 but for the last, sigma'(r_join)).
    """

    knots: np.ndarray
    phi: np.ndarray
    dphi: np.ndarray
    ddphi: np.ndarray
    speed_knots: np.ndarray
    speeds: np.ndarray
    speed_slopes: np.ndarray

    @property
    def r_start(self) -> float:
        return float(self.knots[0])

    @property
    def r_join(self) -> float:
        return float(self.knots[-1])

    def evaluate(self, r) -> PathPoint:
        """phi, phi', phi'', v and v' at r in [r_start, r_join] (float or
        AutoDiffXd r)."""
        value = r if isinstance(r, float) else float(r.value())
        j = int(np.searchsorted(self.knots, value, side="right")) - 1
        j = min(max(j, 0), len(self.knots) - 2)
        h = float(self.knots[j + 1] - self.knots[j])
        u = (r - self.knots[j]) / h
        phi, dphi, ddphi = _quintic_hermite_any(
            u, h, self.phi[j : j + 2], self.dphi[j : j + 2], self.ddphi[j : j + 2], 0
        )
        s, ds = self.speed(r, value)
        norm2 = dphi.dot(dphi)
        norm = np.sqrt(norm2)
        v = s / norm
        dv = ds / norm - s * dphi.dot(ddphi) / (norm2 * norm)
        return PathPoint(phi=phi, dphi=dphi, ddphi=ddphi, v=v, dv=dv)

    def speed(self, r, value: float):
        """(s, ds/dr) at r (float or AutoDiffXd, `value` its float value):
        the cubic Hermite piece through the speed knots, held at the first
        speed before r_start (its slope is 0 there, so that is C^1 too)."""
        knots = self.speed_knots
        if value <= knots[0]:
            return float(self.speeds[0]), 0.0
        i = int(np.searchsorted(knots, value, side="right")) - 1
        i = min(max(i, 0), len(knots) - 2)
        h = float(knots[i + 1] - knots[i])
        t = (r - knots[i]) / h
        t2 = t * t
        t3 = t2 * t
        s0, s1 = self.speeds[i], self.speeds[i + 1]
        m0, m1 = self.speed_slopes[i], self.speed_slopes[i + 1]
        s = (
            (2.0 * t3 - 3.0 * t2 + 1.0) * s0
            + (t3 - 2.0 * t2 + t) * h * m0
            + (-2.0 * t3 + 3.0 * t2) * s1
            + (t3 - t2) * h * m1
        )
        ds = (
            (6.0 * t2 - 6.0 * t) / h * s0
            + (3.0 * t2 - 4.0 * t + 1.0) * m0
            + (-6.0 * t2 + 6.0 * t) / h * s1
            + (3.0 * t2 - 2.0 * t) * m1
        )
        return s, ds


class LeadInPath(ReferencePath):
    """The scenario's path with a lead-in before r_join (module docstring).

    One LeadInPath serves every start of a ScenarioSimulation: the diagram is
    built once, and each run sets its own segment (set_segment) before the
    simulation starts. Without a segment it is the path itself.
    """

    def __init__(self, path: ReferencePath):
        self.path = path
        self.segment: LeadInSegment | None = None

    def set_segment(self, segment: LeadInSegment | None) -> None:
        """The lead-in of the next run (None: none, phi is the path's)."""
        self.segment = segment

    @property
    def num_positions(self) -> int:
        return self.path.num_positions

    @property
    def period(self) -> float | None:
        # With a lead-in phi is not periodic: only the part after r_join is.
        return self.path.period if self.segment is None else None

    def evaluate(self, r) -> PathPoint:
        segment = self.segment
        if segment is not None:
            value = r if isinstance(r, float) else float(r.value())
            if value < segment.r_join:
                return segment.evaluate(r)
        return self.path.evaluate(r)
