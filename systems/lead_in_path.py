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
speed s [rad/s] that rises from s_0 to s_c (a C^1 cubic smoothstep, so the
robot, at rest at t = 0, is not asked for a step in velocity) and, over the
last stretch before the join, blends by the same smoothstep into the
first-order expansion sigma + sigma' (r - r_join) of the path's own joint
speed sigma(r) = v(r) ||phi'(r)||. At r_join, s = sigma and s' = sigma', and
phi is C^2, so v = s / ||phi'|| and v' take the path's values there: v is C^1
throughout. The bounds iota_6 and iota_7 are checked where the lead-in is
made (diagrams/lead_in.py), with the clearance of every factor of Psi.
"""

from dataclasses import dataclass

import numpy as np

from systems.reference_path import PathPoint, ReferencePath, _quintic_hermite_any


def _smoothstep(x):
    """(S, dS/dx) of S(x) = 3 x^2 - 2 x^3 on [0, 1]: S(0) = 0, S(1) = 1,
    S'(0) = S'(1) = 0."""
    return x * x * (3.0 - 2.0 * x), 6.0 * x * (1.0 - x)


@dataclass(frozen=True)
class LeadInSegment:
    """The lead-in spline and its rate law (module docstring).

    Attributes:
        knots: r at the waypoints, increasing, shape (m + 1,); knots[-1] is
            r_join and knots[0] is r(0).
        phi, dphi, ddphi: phi, phi' and phi'' at the knots, shape (m + 1, n).
        start_speed, cruise_speed: s_0 and s_c, the joint speed [rad/s, or m/s
            for a prismatic joint] at r(0) and after the ramp.
        ramp, blend: the lengths in r of the speed's ramp and of its blend
            into the path's joint speed before the join.
        join_speed, join_speed_slope: sigma(r_join) and sigma'(r_join), the
            path's joint speed v ||phi'|| and its derivative in r.
    """

    knots: np.ndarray
    phi: np.ndarray
    dphi: np.ndarray
    ddphi: np.ndarray
    start_speed: float
    cruise_speed: float
    ramp: float
    blend: float
    join_speed: float
    join_speed_slope: float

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
        # the joint speed s(r) and ds/dr: the ramp from s_0 to s_c, held at
        # s_0 before r_start (S'(0) = 0, so that is C^1 too) ...
        s, ds = self.cruise_speed, 0.0
        if value < self.r_start:
            s = self.start_speed
        elif value - self.r_start < self.ramp:
            S, dS = _smoothstep((r - self.r_start) / self.ramp)
            rise = self.cruise_speed - self.start_speed
            s, ds = self.start_speed + rise * S, rise * dS / self.ramp
        # ... blended into sigma + sigma' (r - r_join) before the join
        if self.r_join - value < self.blend:
            H, dH = _smoothstep((r - (self.r_join - self.blend)) / self.blend)
            dH = dH / self.blend
            linear = self.join_speed + self.join_speed_slope * (r - self.r_join)
            s, ds = (
                (1.0 - H) * s + H * linear,
                (1.0 - H) * ds + H * self.join_speed_slope + dH * (linear - s),
            )
        norm2 = dphi.dot(dphi)
        norm = np.sqrt(norm2)
        v = s / norm
        dv = ds / norm - s * dphi.dot(ddphi) / (norm2 * norm)
        return PathPoint(phi=phi, dphi=dphi, ddphi=ddphi, v=v, dv=dv)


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
