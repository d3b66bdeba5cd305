"""The lead-in's planner: a clear, C^2 joint-space path from q(0) onto the path.

``path.lead_in: true`` starts the path where the robot stands
(systems/lead_in_path.py says why Theorem 1 still holds). This module finds
that lead-in for a start q(0) and a join point r_join on the scenario's path:

1. **Where it joins.** A number in ``initial.r0`` is r_join. ``r0: nearest``
   tries the point of the path nearest to q(0) in joint space, then
   JOIN_CANDIDATES points spread over it, nearest first (join_candidates);
   where none gives a lead-in that keeps the bounds of 3 and 4, AHEAD_COUNT
   points further along the path from the nearest (joins_ahead).
2. **The route.** The straight joint-space segment from q(0) to a point
   APPROACH_LENGTH before phi(r_join) along the path's tangent, and on to
   phi(r_join) along that tangent, where it is clear; otherwise OMPL's
   RRT-Connect, its solution shortcut (``PathSimplifier.simplifyMax``) and
   smoothed (``smoothBSpline``). A configuration is valid when every factor
   of Psi is above the clearance margin (the factor's level in metres, the
   free-space monitor's witness, or the end effector's clearance for a
   SphereWorld), every guarded joint is inside its limits by the joint
   margin, and no two links are closer than the self-distance margin
   (SceneGraph, diagrams.scene_distance.SelfDistance). A start closer than a
   margin to its constraint lowers that margin to half its own value, so that
   the route can leave it. A route that would turn back on itself at the
   join meets the path earlier and follows it (_Join.waypoints).
3. **The spline.** A quintic Hermite spline through the route's waypoints
   that joins phi C^2 at r_join (systems.lead_in_path.LeadInSegment). It is
   checked at points at most CHECK_STEP apart in joint space against half
   the planner's margins (the spline rounds the route's corners); where it
   fails, every leg of the route is halved and the spline made again, up to
   REFINEMENTS times.
4. **Its speed.** A profile of the joint speed (_segment): at most the
   cruise speed, ``path.lead_in_speed`` or else the larger of LEAD_IN_SPEED
   and the path's own joint speed at the join, at most VELOCITY_FRACTION of
   the least joint velocity limit; slower where the lead-in bends; its
   acceleration within ``path.lead_in_acceleration``. The cruise speed is
   lowered until the feedforward torque M(phi) qdd + C qd - tau_g along the
   lead-in is within EFFORT_FRACTION of every effort limit and its joint
   acceleration within ACCELERATION_SLACK times the bound.

The planner is seeded from q(0) and r_join, so a start's lead-in is the same
in every process and in every order of a Monte Carlo's runs.
"""

import functools
import hashlib
import math
import time
from dataclasses import dataclass

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import MultibodyForces

from diagrams import robot
from systems import float_kernel
from systems.kinematics import RobotPoints
from systems.lead_in_path import LeadInSegment
from systems.navigation_function import ShapeWorld, clearances, factor_levels
from systems.reference_path import ReferencePath, minimize_over_r

CHECK_STEP = 0.01
"""[rad, or m for a prismatic joint] The largest joint-space step between two
checked points of a lead-in spline, and OMPL's motion-check resolution."""

JOINT_MARGIN = 0.05
"""[rad or m] The planner's least distance of a guarded joint to its limit."""

SELF_DISTANCE_MARGIN = 0.01
"""[m] The planner's least signed distance between two links."""

PLANNERS = ("RRTConnect",)
"""OMPL's planners, tried in turn, each with its share of the budget."""

SMOOTHING_STEPS = 5
"""OMPL's PathSimplifier.smoothBSpline passes over a planned route."""

REFINEMENTS = 4
"""How often the route's legs are halved when the spline through it fails."""

EFFORT_FRACTION = 0.8
"""The lead-in's feedforward torque stays within this fraction of each
joint's effort limit (the rest is left to the feedback part of (19))."""

VELOCITY_FRACTION = 0.5
"""The lead-in's joint speed ||qdot|| is at most this fraction of the least
joint velocity limit (so every |qdot_i| is too)."""

START_SPEED_FRACTION = 0.1
"""s_0 / s_c: the robot starts at rest, so the lead-in's speed ramps up."""

SPEED_SPACING = 0.05
"""[rad, or m] The joint-space spacing of the lead-in's speed knots."""

APPROACH_LENGTH = 0.15
"""[rad] The route's last leg runs along the path's tangent at the join, this
long (at most a third of the distance to the join): the spline then turns
onto the path at a corner between two short legs, rather than over the whole
lead-in."""

LEAD_IN_ACCELERATION = 5.0
"""[rad/s^2, or m/s^2] The least default bound on the lead-in's joint
acceleration along it (``path.lead_in_acceleration`` null: the larger of this
and the path's own largest joint acceleration)."""

ACCELERATION_SLACK = 5.0
"""The lead-in's joint acceleration ||qdd|| may exceed its bound by this
factor (where the spline rounds a corner) before its speed is lowered."""

LEAD_IN_SPEED = 1.0
"""[rad/s, or m/s] The default joint speed ||qdot|| of the lead-in, when the
path's own joint speed at the join is lower."""

REVERSAL_COSINE = -0.5
"""A route whose leg into the approach point makes an angle with the path's
tangent whose cosine is below this turns beside the path first."""

FOLLOW_SPACING = 0.1
"""[rad] The spacing of the path's points a reversing route follows."""

JOIN_CANDIDATES = 12
"""``r0: nearest`` tries the nearest point of the path, then this many points
spread over it: the first whose straight lead-in is clear and keeps the speed
law's bounds, else the planner routes to whichever it reaches first."""

AHEAD_SPACING = 0.2
AHEAD_COUNT = 8
"""``r0: nearest`` with no lead-in onto those joins: then AHEAD_COUNT points
further along the path from its nearest one, AHEAD_SPACING [rad] of joint
arc apart (joins_ahead). A start close to the path but across it has too
little room there to turn onto the path at the path's speed."""

JOIN_TOLERANCE = 1e-9
"""[rad] A start closer than this to phi(r_join) needs no lead-in."""


class NoLeadIn(ValueError):
    """No clear lead-in was found (the message says why, in one sentence)."""


@dataclass(frozen=True)
class Margins:
    """The least values a valid configuration keeps (module docstring)."""

    clearance: float  # [m]
    joint: float  # [rad or m]
    self_distance: float  # [m]

    def halved(self) -> "Margins":
        return Margins(self.clearance / 2, self.joint / 2, self.self_distance / 2)


@dataclass(frozen=True)
class LeadIn:
    """A start's lead-in.

    Attributes:
        segment: the spline and its rate law (the controller's path before
            r_join).
        waypoints: the route, q(0) first and phi(r_join) last, shape (m+1, n).
        planner: "straight", or the OMPL planner that found the route.
        length: the spline's joint-space length [rad, or m].
        duration: the time the lead-in takes at its assigned rate v [s].
        least_clearance, least_joint_margin, least_self_distance: the least
            values along the checked spline (inf where not applicable).
        speed: s_c, the lead-in's joint speed [rad/s].
        planning_time: [s], wall time.
    """

    segment: LeadInSegment
    waypoints: np.ndarray
    planner: str
    length: float
    duration: float
    least_clearance: float
    least_joint_margin: float
    least_self_distance: float
    speed: float
    planning_time: float

    def summary(self) -> dict:
        """summary.json ``lead_in``."""

        def finite(x):
            return None if not math.isfinite(x) else float(x)

        return {
            "length": float(self.length),
            "duration": float(self.duration),
            "planner": self.planner,
            "waypoints": [[float(x) for x in w] for w in self.waypoints],
            "r_start": self.segment.r_start,
            "r_join": self.segment.r_join,
            "speed": float(self.speed),
            "min_clearance": finite(self.least_clearance),
            "min_joint_limit_margin": finite(self.least_joint_margin),
            "min_self_distance": finite(self.least_self_distance),
            "planning_time_s": float(self.planning_time),
        }


class FreeSpaceCheck:
    """The planner's validity check: the margins of a configuration q."""

    def __init__(self, scenario, plant: MultibodyPlant):
        from diagrams.scene_distance import SelfDistance

        self._plant = plant
        self._context = plant.CreateDefaultContext()
        world = scenario.world()
        self._world = world
        self._shapes = isinstance(world, ShapeWorld)
        spheres = world.spheres if self._shapes else ()
        self._points = RobotPoints(
            plant,
            scenario.arm.end_effector_frame,
            spheres,
            robot.task_dimension(scenario),
        )
        self._chain = None
        try:
            from systems.chain_model import ChainModel, UnsupportedModel

            self._chain = ChainModel.from_plant(
                plant,
                scenario.arm.end_effector_frame,
                spheres,
                robot.task_dimension(scenario),
            )
        except UnsupportedModel:
            pass  # the plant's kinematics serve
        self._pair_arrays = (
            float_kernel.pair_arrays(world)[:-1] if self._shapes else None
        )
        limits = getattr(world, "joint_limits", ()) or ()
        self._limit_index = np.array([j.index for j in limits], dtype=np.int64)
        self._lower = np.array([j.lower for j in limits], dtype=float)
        self._upper = np.array([j.upper for j in limits], dtype=float)
        self._self = SelfDistance(scenario.arm.urdf)
        if self._self.num_pairs == 0:
            self._self = None
        self.evaluations = 0
        # what a lead-in depends on: the model, the workspace and the path
        parts = scenario.to_dict()
        text = repr([parts[key] for key in ("arm", "workspace", "path")])
        self.key = hashlib.sha256(text.encode()).hexdigest()

    def clearance(self, q) -> float:
        """The least factor level (ShapeWorld) or the end effector's least
        clearance (SphereWorld) at q [m]."""
        q = np.asarray(q, dtype=float)
        if self._chain is not None:
            points = self._chain.positions(q)
        else:
            self._plant.SetPositions(self._context, q)
            points = self._points.positions(self._context)
        if not self._shapes:
            return float(np.min(clearances(points[0], self._world)))
        if self._pair_arrays is not None:
            return float(float_kernel.least_pair_level(points, *self._pair_arrays)[0])
        return float(np.min(factor_levels(points, self._world)))

    def joint_margin(self, q) -> float:
        """The least distance of a guarded joint to its limit (inf: none)."""
        if not self._limit_index.size:
            return math.inf
        q = np.asarray(q, dtype=float)[self._limit_index]
        return float(np.min(np.minimum(q - self._lower, self._upper - q)))

    def self_distance(self, q, bound: float = math.inf) -> float:
        """The least signed distance between two links at q, or inf when the
        model has no pair or every pair is farther than `bound` [m]."""
        if self._self is None:
            return math.inf
        found = self._self.distance(q, bound)
        return math.inf if found is None else found["distance"]

    def valid(self, q, margins: Margins) -> bool:
        self.evaluations += 1
        return (
            self.joint_margin(q) >= margins.joint
            and self.clearance(q) >= margins.clearance
            and self.self_distance(q, margins.self_distance) >= margins.self_distance
        )

    def margins_at_start(self, q0, clearance: float) -> Margins:
        """The planner's margins for a start q(0) (module docstring, 2).

        Raises:
            NoLeadIn: q(0) is not in F, or two links touch at q(0).
        """
        start = Margins(
            self.clearance(q0), self.joint_margin(q0), self.self_distance(q0)
        )
        if start.clearance <= 0.0 or start.joint <= 0.0:
            raise NoLeadIn("q(0) is not in F: a factor of Psi is not positive there")
        if start.self_distance <= 0.0:
            raise NoLeadIn(
                f"two links touch at q(0) (signed distance {start.self_distance:.4g}"
                " m): the start folds the arm into itself"
            )
        return Margins(
            min(clearance, start.clearance / 2),
            min(JOINT_MARGIN, start.joint / 2),
            min(SELF_DISTANCE_MARGIN, start.self_distance / 2),
        )


def _path_grid(path: ReferencePath, count: int) -> np.ndarray:
    if path.period is not None:
        return np.linspace(0.0, path.period, count, endpoint=False)
    return np.linspace(*path.curve.domain, count)


def nearest_join(path: ReferencePath, q0: np.ndarray) -> float:
    """The r of the path nearest to q(0) in joint space."""

    def distance(r):
        return float(np.linalg.norm(path.phi(float(r)) - q0))

    return minimize_over_r(distance, _path_grid(path, 720))[0]


def join_candidates(path: ReferencePath, q0: np.ndarray) -> list[float]:
    """``r0: nearest``: the nearest point of the path, then JOIN_CANDIDATES
    points spread evenly over a lap (or the domain), nearest first."""
    grid = _path_grid(path, JOIN_CANDIDATES)
    distances = [float(np.linalg.norm(path.phi(float(r)) - q0)) for r in grid]
    order = np.argsort(distances, kind="stable")
    return [nearest_join(path, q0)] + [float(grid[i]) for i in order]


def joins_ahead(path: ReferencePath, q0: np.ndarray) -> list[float]:
    """``r0: nearest``'s second try: AHEAD_COUNT points of the path further
    along it from the nearest one, AHEAD_SPACING apart in joint-space arc
    length (within a lap, or the domain)."""
    r = nearest_join(path, q0)
    end = r + path.period if path.period is not None else path.curve.domain[1]
    out, arc, previous = [], 0.0, path.phi(float(r))
    while len(out) < AHEAD_COUNT:
        speed = float(np.linalg.norm(path.evaluate(float(r)).dphi))
        step = 0.1 * AHEAD_SPACING / max(speed, 1e-9)
        r += step
        if r >= end:
            break
        point = path.phi(float(r))
        arc += float(np.linalg.norm(point - previous))
        previous = point
        if arc >= AHEAD_SPACING * (len(out) + 1):
            out.append(float(r))
    return out


def _seed(q0: np.ndarray, goals: np.ndarray) -> int:
    """OMPL's seed for a problem: the same problem, the same route."""
    data = np.append(q0, goals).astype(float).tobytes()
    digest = hashlib.sha256(data).digest()
    return int.from_bytes(digest[:4], "little") % (2**31 - 1) + 1


def _planning_bounds(plant: MultibodyPlant, q0, q1):
    """The box the planner samples: the model's position limits where finite,
    else pi beyond both ends."""
    lower = np.asarray(plant.GetPositionLowerLimits(), dtype=float)
    upper = np.asarray(plant.GetPositionUpperLimits(), dtype=float)
    ends = np.vstack([q0, q1])
    low = ends.min(axis=0) - math.pi
    high = ends.max(axis=0) + math.pi
    return np.where(np.isfinite(lower), lower, low), np.where(
        np.isfinite(upper), upper, high
    )


def plan_route(check: FreeSpaceCheck, plant, q0, goals, margins: Margins, time_budget):
    """OMPL RRT-Connect from q0 to the nearest reachable of `goals` (rows),
    simplified by OMPL's shortcutting.

    Returns:
        (waypoints (m+1, n), the index of the goal reached, the planner's
        name).

    Raises:
        NoLeadIn: no route within the time budget, or OMPL is missing.
    """
    try:
        from ompl import base as ob
        from ompl import geometric as og
        from ompl import util as ou
    except ImportError:
        raise NoLeadIn(
            "the straight lead-in is not clear and OMPL is not installed "
            "(pip install ompl) to plan around the obstacles"
        ) from None
    goals = np.atleast_2d(goals)
    n = len(q0)
    low, high = _planning_bounds(plant, q0, goals)
    space = ob.RealVectorStateSpace(n)
    bounds = ob.RealVectorBounds(n)
    for i in range(n):
        bounds.setLow(i, float(low[i]))
        bounds.setHigh(i, float(high[i]))
    space.setBounds(bounds)
    setup = og.SimpleSetup(space)
    setup.setStateValidityChecker(
        lambda s: bool(check.valid(np.array([s[i] for i in range(n)]), margins))
    )
    info = setup.getSpaceInformation()
    info.setStateValidityCheckingResolution(
        CHECK_STEP / float(np.linalg.norm(high - low))
    )
    start = space.allocState()
    for i in range(n):
        start[i] = float(q0[i])
    setup.setStartState(start)
    goal = ob.GoalStates(info)
    for row in goals:
        state = space.allocState()
        for i in range(n):
            state[i] = float(row[i])
        goal.addState(state)
    setup.setGoal(goal)
    level = ou.getLogLevel()
    ou.setLogLevel(ou.LogLevel.LOG_NONE)  # the reseeding's warning
    try:
        # each planner in turn, with its share of the budget (RRT-Connect
        # alone: splitting its 30 s with LBKPIECE1 lost three routes of the
        # Panda that RRT-Connect finds in 20 to 32 s, and gained none)
        for name in PLANNERS:
            setup.clear()
            setup.setPlanner(getattr(og, name)(info))
            ou.RNG.setSeed(_seed(q0, goals))
            solved = setup.solve(float(time_budget) / len(PLANNERS))
            if setup.haveExactSolutionPath():
                break
        else:
            raise NoLeadIn(
                f"no clear lead-in found within {time_budget:g} s of planning "
                f"(OMPL {' then '.join(PLANNERS)}: {solved})"
            )
        route = setup.getSolutionPath()
        simplifier = og.PathSimplifier(info)
        simplifier.simplifyMax(route)
        # rounds the shortcut route's corners (a B-spline's control points
        # moved where they stay valid): the lead-in's curvature, and so its
        # acceleration at speed, is what the corners leave
        simplifier.smoothBSpline(route, SMOOTHING_STEPS)
        waypoints = np.array(
            [[s[i] for i in range(n)] for s in route.getStates()], dtype=float
        )
    finally:
        ou.setLogLevel(level)
    reached = int(np.argmin(np.linalg.norm(goals - waypoints[-1], axis=1)))
    waypoints[0], waypoints[-1] = q0, goals[reached]
    return waypoints, reached, name


def _spline(waypoints, point, r_join: float):
    """Knots, phi, phi', phi'' of the lead-in through `waypoints` joining the
    path's `point` (phi, phi', phi'' at r_join) (systems/lead_in_path.py)."""
    chords = np.linalg.norm(np.diff(waypoints, axis=0), axis=1)
    keep = np.append(True, chords > 1e-12)
    waypoints = waypoints[keep]
    chords = chords[chords > 1e-12]
    arc = np.append(0.0, np.cumsum(chords))
    c = float(np.linalg.norm(point.dphi))
    knots = r_join - (arc[-1] - arc) / c
    m = len(waypoints) - 1
    dphi = np.zeros_like(waypoints)
    ddphi = np.zeros_like(waypoints)
    units = np.diff(waypoints, axis=0) / chords[:, np.newaxis]
    dphi[0] = units[0] * c
    for i in range(1, m):
        # along the bisector of the two legs, at the path's scale: never zero
        # at a sharp corner, where a chord-difference slope would vanish and
        # v = s / ||phi'|| with it grow without bound
        bisector = units[i - 1] + units[i]
        norm = float(np.linalg.norm(bisector))
        dphi[i] = (bisector / norm if norm > 1e-6 else units[i]) * c
    dphi[m], ddphi[m] = point.dphi, point.ddphi
    waypoints = waypoints.copy()
    waypoints[m] = point.phi
    return knots, waypoints, dphi, ddphi


def _samples(segment: LeadInSegment, length: float) -> np.ndarray:
    """r along the lead-in with joint-space steps at most about CHECK_STEP."""
    count = max(int(math.ceil(2.0 * length / CHECK_STEP)), 8)
    r = np.linspace(segment.r_start, segment.r_join, count + 1)
    phi = np.array([segment.evaluate(float(x)).phi for x in r])
    steps = np.linalg.norm(np.diff(phi, axis=0), axis=1)
    if steps.max() > CHECK_STEP:  # a strongly curved stretch: sample finer
        count = int(math.ceil(count * steps.max() / CHECK_STEP))
        r = np.linspace(segment.r_start, segment.r_join, count + 1)
    return r


def _spline_margins(check: FreeSpaceCheck, q: np.ndarray, margins: Margins):
    """(least clearance, joint margin, self distance) along rows of q, and
    whether all of them keep `margins`."""
    least = [math.inf, math.inf, math.inf]
    for row in q:
        least[0] = min(least[0], check.clearance(row))
        least[1] = min(least[1], check.joint_margin(row))
        least[2] = min(least[2], check.self_distance(row, max(least[2], 0.1)))
    ok = (
        least[0] >= margins.clearance
        and least[1] >= margins.joint
        and least[2] >= margins.self_distance
    )
    return least, ok


def _join_speed(point) -> tuple[float, float]:
    """sigma = v ||phi'|| and d sigma / dr at a path point."""
    c = float(np.linalg.norm(point.dphi))
    sigma = float(point.v) * c
    slope = float(point.dv) * c + float(point.v) * float(point.dphi @ point.ddphi) / c
    return sigma, slope


def _segment(
    knots, phi, dphi, ddphi, point, speed, length, acceleration
) -> LeadInSegment:
    """The lead-in's segment with its speed profile (systems.lead_in_path):
    the joint speed s at knots SPEED_SPACING apart in joint-space length, at
    most `speed`, at most sqrt(acceleration / kappa) where the lead-in bends
    with curvature kappa (the acceleration across it), a tenth of `speed` at
    r(0) and the path's sigma at the join; then a forward and a backward pass
    keep |s_{i+1}^2 - s_i^2| <= acceleration dlambda / 1.5 between knots,
    which bounds the acceleration along it, s ds/dlambda, of the cubic
    Hermite piece with flat ends by `acceleration` (its slope peaks at 1.5
    |ds| / dlambda). The path's sigma is kept where the lead-in is too short
    to reach it within the bound (the feedforward check then decides)."""
    sigma, slope = _join_speed(point)
    geometry = _geometry(knots, phi, dphi, ddphi)
    count = max(int(math.ceil(length / SPEED_SPACING)), 2)
    r = np.linspace(knots[0], knots[-1], count + 1)
    points = [geometry.evaluate(float(x)) for x in r]
    # the largest curvature over each knot's two intervals, sampled finer
    fine = np.linspace(knots[0], knots[-1], 8 * count + 1)
    bends = np.array([_curvature(geometry.evaluate(float(x))) for x in fine])
    curvature = np.array(
        [float(bends[max(0, 8 * k - 8) : 8 * k + 9].max()) for k in range(len(r))]
    )
    cap = np.minimum(speed, np.sqrt(acceleration / np.maximum(curvature, 1e-12)))
    speeds = cap.copy()
    speeds[0] = min(START_SPEED_FRACTION * speed, cap[0])
    steps = np.linalg.norm(np.diff([p.phi for p in points], axis=0), axis=1)
    budget = acceleration * steps / 1.5
    for k in range(1, len(r)):  # speeding up within the bound
        speeds[k] = min(speeds[k], math.sqrt(speeds[k - 1] ** 2 + budget[k - 1]))
    speeds[-1] = sigma
    for k in range(len(r) - 2, -1, -1):  # and slowing down
        speeds[k] = min(speeds[k], math.sqrt(speeds[k + 1] ** 2 + budget[k]))
    slopes = np.zeros(len(r))
    slopes[-1] = slope
    return LeadInSegment(
        knots=knots,
        phi=phi,
        dphi=dphi,
        ddphi=ddphi,
        speed_knots=r,
        speeds=speeds,
        speed_slopes=slopes,
    )


def _geometry(knots, phi, dphi, ddphi) -> LeadInSegment:
    """The spline alone, with a constant speed (for its phi, phi', phi'')."""
    return LeadInSegment(
        knots=knots,
        phi=phi,
        dphi=dphi,
        ddphi=ddphi,
        speed_knots=np.array([knots[0], knots[-1]]),
        speeds=np.ones(2),
        speed_slopes=np.zeros(2),
    )


def _curvature(p) -> float:
    """||phi''_perp|| / ||phi'||^2, the curvature of phi in joint space."""
    norm2 = float(p.dphi @ p.dphi)
    normal = p.ddphi - (p.ddphi @ p.dphi) / norm2 * p.dphi
    return float(np.linalg.norm(normal)) / norm2


def path_acceleration(path: ReferencePath) -> float:
    """The path's own largest joint acceleration ||phi'' v^2 + phi' v' v||
    over a lap (or its domain) once converged (720 points) [rad/s^2]."""
    if id(path) not in _ACCELERATIONS:
        largest = 0.0
        for r in _path_grid(path, 720):
            p = path.evaluate(float(r))
            largest = max(
                largest, float(np.linalg.norm(p.ddphi * p.v**2 + p.dphi * p.dv * p.v))
            )
        _ACCELERATIONS[id(path)] = (path, largest)
    return _ACCELERATIONS[id(path)][1]


_ACCELERATIONS: dict = {}


def _feedforward(plant: MultibodyPlant, segment: LeadInSegment, r: np.ndarray):
    """|M(phi) qdd + C(phi, qd) qd - tau_g(phi)| along the lead-in at r,
    with qd = phi' v and qdd = phi'' v^2 + phi' v' v (converged), shape
    (len(r), nv); the rate v at each r; and the largest ||qdd||."""
    context = plant.CreateDefaultContext()
    forces = MultibodyForces(plant)
    torque, rates, largest = [], [], 0.0
    for x in r:
        p = segment.evaluate(float(x))
        qd = p.dphi * p.v
        qdd = p.ddphi * p.v**2 + p.dphi * p.dv * p.v
        largest = max(largest, float(np.linalg.norm(qdd)))
        plant.SetPositions(context, p.phi)
        plant.SetVelocities(context, qd)
        forces.SetZero()
        plant.CalcForceElementsContribution(context, forces)
        torque.append(np.abs(plant.CalcInverseDynamics(context, qdd, forces)))
        rates.append(float(p.v))
    return np.array(torque), np.array(rates), largest


def _duration(r: np.ndarray, rates: np.ndarray) -> float:
    inverse = 1.0 / rates
    return float(np.sum(0.5 * (inverse[1:] + inverse[:-1]) * np.diff(r)))


def _effort_limits(plant: MultibodyPlant) -> np.ndarray:
    limits = np.full(plant.num_velocities(), np.inf)
    for index in plant.GetJointActuatorIndices():
        actuator = plant.get_joint_actuator(index)
        limits[actuator.joint().velocity_start()] = actuator.effort_limit()
    return limits


@dataclass(frozen=True)
class _Join:
    r: float
    point: object  # the path's PathPoint at r
    approach: np.ndarray  # the route's last waypoint before phi(r)
    length: float  # the approach leg's length
    tangent: np.ndarray  # phi'(r) / ||phi'(r)||
    path: ReferencePath
    acceleration: float

    def waypoints(self, previous: np.ndarray) -> np.ndarray:
        """The route's last waypoints after `previous`, ending at phi(r).

        The route must meet the path moving along it. Where `previous` lies
        behind the join (the leg into the approach point makes an angle with
        the tangent whose cosine is at least REVERSAL_COSINE), they are the
        approach point and phi(r). Otherwise the route would reverse there,
        where a spline's phi' nearly vanishes and v = s / ||phi'|| grows: it
        meets the path earlier instead, at the first r_e back from r (by at
        least what the speed needs to reach the path's own within the
        acceleration bound) that `previous` lies behind, and follows the
        path (points FOLLOW_SPACING apart) from r_e to r. The path keeps
        epsilon from the boundary of F, and a spline through its points stays
        within a small fraction of their spacing of it.
        """
        if _behind(previous, self.approach, self.tangent):
            return np.array([self.approach, self.point.phi])
        sigma = _join_speed(self.point)[0]
        least = APPROACH_LENGTH + 1.5 * sigma**2 / self.acceleration
        step = FOLLOW_SPACING / float(np.linalg.norm(self.point.dphi))
        period = self.path.period
        if period is None:
            lap = self.r - self.path.curve.domain[0]
        else:
            lap = period
        points, arc, r = [self.point.phi], 0.0, self.r
        while r > self.r - lap:
            r -= step
            point = self.path.evaluate(float(r))
            arc += float(np.linalg.norm(point.phi - points[-1]))
            points.append(point.phi)
            tangent = point.dphi / float(np.linalg.norm(point.dphi))
            approach = point.phi - APPROACH_LENGTH * tangent
            if arc >= least and _behind(previous, approach, tangent):
                points.append(approach)
                break
        return np.array(points[::-1])


def _end_along_path(check, route: np.ndarray, join: _Join, margins) -> np.ndarray:
    """`route` (from q(0), its goal left off) ended along the path: from the
    last of its waypoints at least twice the approach leg away from which the
    leg to the ending that _Join.waypoints gives is clear, else from its last
    waypoint (the spline's check then decides)."""
    for k in range(len(route) - 1, -1, -1):
        ending = join.waypoints(route[k])
        # a leg into the ending shorter than twice the approach leg would
        # make the turn onto the path a tight one
        near = np.linalg.norm(ending[0] - route[k]) < 2.0 * join.length
        if k > 0 and near:
            continue
        if _leg_clear(check, route[k], ending[0], margins):
            return np.vstack([route[: k + 1], ending])
    return np.vstack([route, join.waypoints(route[-1])])


def _leg_clear(check, a, b, margins) -> bool:
    """Whether the straight joint-space leg a -> b keeps `margins` at points
    at most CHECK_STEP apart."""
    count = max(int(math.ceil(float(np.linalg.norm(b - a)) / CHECK_STEP)), 1)
    return all(
        check.valid(a + (b - a) * t, margins) for t in np.linspace(0, 1, count + 1)
    )


def _behind(previous, approach, tangent) -> bool:
    """Whether the leg previous -> approach runs along `tangent` (cosine at
    least REVERSAL_COSINE)."""
    leg = approach - previous
    norm = float(np.linalg.norm(leg))
    return norm == 0.0 or float(leg @ tangent) / norm >= REVERSAL_COSINE


def _join(path: ReferencePath, q0: np.ndarray, r: float, acceleration) -> _Join:
    point = path.evaluate(float(r))
    norm = float(np.linalg.norm(point.dphi))
    if not norm > 0.0:
        raise NoLeadIn(f"phi'(r) is zero at the join r = {r:.6g}")
    sigma = _join_speed(point)[0]
    # long enough to turn onto the path at its own speed: s^2 / l <= a
    length = max(APPROACH_LENGTH, sigma**2 / acceleration)
    length = min(length, float(np.linalg.norm(point.phi - q0)) / 3.0)
    tangent = point.dphi / norm
    approach = point.phi - length * tangent
    return _Join(float(r), point, approach, length, tangent, path, acceleration)


def _fit(check: FreeSpaceCheck, route: np.ndarray, join: _Join, speed, margins):
    """The spline through `route` onto the path at `join` and its samples,
    with its least margins, or None when it does not keep `margins`."""
    knots, phi, dphi, ddphi = _spline(route, join.point, join.r)
    segment = _geometry(knots, phi, dphi, ddphi)
    length = _spline_length(segment)
    r = _samples(segment, length)
    q = np.array([segment.evaluate(float(x)).phi for x in r])
    least, ok = _spline_margins(check, q, margins)
    if not ok:
        return None
    return (knots, phi, dphi, ddphi), length, r, least


def make_lead_in(
    scenario,
    plant: MultibodyPlant,
    path: ReferencePath,
    q0: np.ndarray,
    r_join: float | None = None,
    *,
    check: FreeSpaceCheck | None = None,
) -> LeadIn | None:
    """The lead-in from q(0) onto the path (module docstring), or None when
    q(0) is already on the path at r_join.

    Args:
        scenario: the scenario (``path.lead_in_speed``,
            ``path.lead_in_clearance``, ``path.lead_in_planning_time``).
        plant: a finalized float plant of the model.
        path: the scenario's path (without a lead-in).
        q0: the start.
        r_join: where the lead-in joins the path; None: the rule of
            ``r0: nearest`` (join_candidates).
        check: a FreeSpaceCheck of the scenario, made when not given.

    Raises:
        NoLeadIn: one sentence saying why there is none.
    """
    q0 = np.asarray(q0, dtype=float)
    check = check or FreeSpaceCheck(scenario, plant)
    # Deterministic, so one plan serves every law run from the same start.
    key = (check.key, q0.tobytes(), None if r_join is None else float(r_join))
    if key not in _PLANS:
        if len(_PLANS) >= PLAN_CACHE_SIZE:
            _PLANS.pop(next(iter(_PLANS)))
        try:
            _PLANS[key] = _make_lead_in(scenario, plant, path, q0, r_join, check)
        except NoLeadIn as error:
            _PLANS[key] = error
    plan = _PLANS[key]
    if isinstance(plan, NoLeadIn):
        raise NoLeadIn(str(plan))
    return plan


PLAN_CACHE_SIZE = 64
"""Lead-ins kept per process (the laws of a Monte Carlo sample share one)."""

_PLANS: dict = {}


def _make_lead_in(scenario, plant, path, q0, r_join, check) -> LeadIn | None:
    started = time.perf_counter()
    p = scenario.path
    margins = check.margins_at_start(q0, p.lead_in_clearance)
    acceleration = p.lead_in_acceleration
    if acceleration is None:
        acceleration = max(LEAD_IN_ACCELERATION, path_acceleration(path))
    rs = [float(r_join)] if r_join is not None else join_candidates(path, q0)
    joins = [_join(path, q0, r, acceleration) for r in rs]
    if np.linalg.norm(joins[0].point.phi - q0) <= JOIN_TOLERANCE:
        return None
    joins = [j for j in joins if check.valid(j.point.phi, margins)]
    if not joins:
        raise NoLeadIn(
            "the path's point at the join is closer to an obstacle, a joint "
            "limit or another link than the lead-in's margins"
            + (f" (r = {r_join:.6g})" if r_join is not None else " everywhere tried")
        )
    plan = functools.partial(
        _plan_onto, scenario, plant, check, q0, margins, acceleration, started
    )
    try:
        return plan(joins)
    except NoLeadIn as error:
        if r_join is not None:
            raise
        first = error
    # r0: nearest, and no lead-in onto the joins above: a start close to the
    # path but across it has too little room to turn onto the path and reach
    # its speed within the acceleration bound; further along there is room
    ahead = [_join(path, q0, r, acceleration) for r in joins_ahead(path, q0)]
    ahead = [j for j in ahead if check.valid(j.point.phi, margins)]
    if not ahead:
        raise NoLeadIn(str(first))
    try:
        return plan(ahead)
    except NoLeadIn as error:
        raise NoLeadIn(f"{error}, also for joins further along the path") from None


def _plan_onto(scenario, plant, check, q0, margins, acceleration, started, joins):
    """The lead-in from q(0) onto the first of `joins` (a straight route
    where one is clear, else the planner's to the nearest it reaches) whose
    spline keeps the margins and whose speed profile keeps the feedforward
    and acceleration bounds; raises NoLeadIn when there is none."""
    p = scenario.path
    # the speed: given, else the path's joint speed at the join, capped
    velocity = np.asarray(plant.GetVelocityUpperLimits(), dtype=float)

    def speed_at(join):
        speed = p.lead_in_speed
        if speed is None:
            own = float(join.point.v) * float(np.linalg.norm(join.point.dphi))
            speed = max(LEAD_IN_SPEED, own)
        if np.isfinite(velocity).any():
            speed = min(speed, VELOCITY_FRACTION * float(np.min(velocity)))
        return speed

    refusal = None
    for join in joins:
        route = np.vstack([q0, join.waypoints(q0)])
        fitted = _fit(check, route, join, speed_at(join), margins.halved())
        if fitted is None:
            continue
        try:
            return _timed(
                plant,
                fitted,
                join,
                route,
                "straight",
                speed_at(join),
                acceleration,
                started,
            )
        except NoLeadIn as error:
            refusal = error
    # each join's route from q(0) ends along the path (_Join.waypoints):
    # the planner goes to its first waypoint
    endings = [j.waypoints(q0) for j in joins]
    route, reached, planner = plan_route(
        check,
        plant,
        q0,
        np.array([ending[0] for ending in endings]),
        margins,
        p.lead_in_planning_time,
    )
    join = joins[reached]
    # the planned route ended along the path, then as planned
    routes = (
        _end_along_path(check, route[:-1], join, margins),
        np.vstack([route, endings[reached][1:]]),
    )
    fitted = None
    for route in routes:
        for _ in range(REFINEMENTS + 1):
            fitted = _fit(check, route, join, speed_at(join), margins.halved())
            if fitted is not None:
                break
            route = _halve_legs(route)
        if fitted is not None:
            break
    else:
        raise refusal or NoLeadIn(
            "the spline through the planned route comes closer to an "
            "obstacle, a joint limit or another link than half the "
            f"lead-in's margins, after {REFINEMENTS} refinements"
        )
    return _timed(
        plant, fitted, join, route, planner, speed_at(join), acceleration, started
    )


def _timed(plant, fitted, join, route, planner, speed, acceleration, started):
    """The LeadIn of a fitted spline with the fastest speed profile (cruise
    speed lowered by 0.8 up to 40 times) that keeps the feedforward torque
    and the joint acceleration within their bounds; raises NoLeadIn when no
    cruise speed does (near the join the speed is the path's own)."""
    arrays, length, r, least = fitted
    limits = _effort_limits(plant)
    for _ in range(40):
        segment = _segment(*arrays, join.point, speed, length, acceleration)
        torque, rates, largest = _feedforward(plant, segment, r)
        torque_ok = bool(np.all(torque <= EFFORT_FRACTION * limits[np.newaxis, :]))
        if torque_ok and largest <= ACCELERATION_SLACK * acceleration:
            break
        speed *= 0.8
    else:
        if not torque_ok:
            raise NoLeadIn(
                f"the lead-in's feedforward torque exceeds {EFFORT_FRACTION:g} of "
                "an effort limit at every speed tried"
            )
        raise NoLeadIn(
            f"the lead-in's joint acceleration exceeds {ACCELERATION_SLACK:g} "
            f"times the bound of {acceleration:.4g} rad/s^2 at every speed tried "
            f"(it reaches {largest:.4g} where it turns onto the path)"
        )
    if not np.all(rates > 0.0):
        raise NoLeadIn("the lead-in's rate law is not positive along it")
    return LeadIn(
        segment=segment,
        waypoints=route,
        planner=planner,
        length=length,
        duration=_duration(r, rates),
        least_clearance=least[0],
        least_joint_margin=least[1],
        least_self_distance=least[2],
        speed=speed,
        planning_time=time.perf_counter() - started,
    )


def _spline_length(segment: LeadInSegment) -> float:
    r = np.linspace(segment.r_start, segment.r_join, 401)
    phi = np.array([segment.evaluate(float(x)).phi for x in r])
    return float(np.sum(np.linalg.norm(np.diff(phi, axis=0), axis=1)))


def _halve_legs(route: np.ndarray) -> np.ndarray:
    middle = 0.5 * (route[1:] + route[:-1])
    out = np.empty((2 * len(route) - 1, route.shape[1]))
    out[0::2], out[1::2] = route, middle
    return out
