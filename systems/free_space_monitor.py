"""Ends a simulation the moment the end effector leaves F, found by Drake.

Leaving F is an event: a witness function on the least clearance of the end
effector to the wall and the obstacles,

    w(q) = min_i c_i(f(q)),   c_1 = rho_1 - ||x - p_1||,  c_i = ||x - p_i|| - rho_i,

changes sign exactly where some O_i(f(q)) of (14)-(15) does (c_i and O_i
have the same sign and zero set; c_i is in metres on every circle, where O_i
is scaled by each radius). Its PublishEvent ends the run with
EventStatus.ReachedTermination. The Simulator localises the crossing inside
the integrator step that contains it, to 0.01 times the context's accuracy
in time (Drake's witness isolation; the accuracy must be set on the context,
``context.SetAccuracy``), so no exit is missed however long the steps are.

For a ShapeWorld (collision spheres on the links, shapes other than
spheres), the witness is the least level over every factor of Psi,
``navigation_function.factor_levels``: each has its factor's sign and zero
set, so the run ends the moment any point of the robot (the end effector or
a collision sphere) reaches any shape it must avoid.
"""

import math

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import (
    EventStatus,
    LeafSystem,
    PublishEvent,
    WitnessFunctionDirection,
)

from systems import float_kernel
from systems.kinematics import PlantKinematics, RobotPoints
from systems.navigation_function import ShapeWorld, SphereWorld


class FreeSpaceMonitor(LeafSystem):
    """Ends the simulation when the end effector leaves F, and records where.

    .. pydrake_system::

        name: FreeSpaceMonitor
        input_ports:
        - state

    Float only (it stops simulations; analysis diagrams leave it out).

    Attributes:
        exit: None, or {"time", "obstacle", "position"} of the exit (obstacle
            "boundary" or the 0-based index into the obstacles), the
            summary.json ``collision`` entry; for a ShapeWorld also
            "sphere" (the collision sphere's 0-based index, or
            "end_effector"), and "position" is that point's. Call reset()
            before each run.
    """

    def __init__(
        self,
        plant: MultibodyPlant,
        end_effector_frame: str,
        world: SphereWorld | ShapeWorld,
        *,
        robot_points=None,
    ):
        """
        Args:
            plant: the finalized plant whose state the port receives.
            end_effector_frame: the frame whose origin is the end effector.
            world: the workspace F, of dimension d.
            robot_points: q -> the guarded points at q (the end effector,
                shape (d,), for a SphereWorld; with the collision spheres,
                shape (num_points, d), for a ShapeWorld), computed elsewhere
                from the same model: the controller's robot_points, which
                shares its kinematics. None: this system's own copy.
        """
        super().__init__()
        nq = plant.num_positions()
        self._nq = nq
        self._state_port = self.DeclareVectorInputPort(
            "state", nq + plant.num_velocities()
        )
        self._kinematics = PlantKinematics(
            plant, end_effector_frame, world.boundary_center.size
        )
        self._points = None
        self._robot_points = robot_points
        if isinstance(world, ShapeWorld) and world.sphere_world is not None:
            world = world.sphere_world
        if isinstance(world, ShapeWorld):
            self._points = RobotPoints(
                plant, end_effector_frame, world.spheres, world.dimension
            )
            self._plant = plant
            self._plant_context = plant.CreateDefaultContext()
            self._pair_arrays = float_kernel.pair_arrays(world)
        self._world = world
        # joint limits (ShapeWorld.joint_limits) as arrays: q_i - lower and
        # upper - q_i are the witness's joint-space levels [rad or m]
        limits = getattr(world, "joint_limits", ())
        self._limits = limits
        self._limit_index = np.array([j.index for j in limits], dtype=np.int64)
        self._limit_lower = np.array([j.lower for j in limits], dtype=float)
        self._limit_upper = np.array([j.upper for j in limits], dtype=float)
        self._circles = (
            None
            if self._points is not None
            else (
                np.ascontiguousarray(world.centers),
                np.ascontiguousarray(world.signs),
                np.ascontiguousarray(world.radii),
            )
        )
        self._witness = self.MakeWitnessFunction(
            "the end effector leaves F",
            WitnessFunctionDirection.kPositiveThenNonPositive,
            self._least_clearance,
            PublishEvent(self._on_exit),
        )
        self.exit = None
        self.witness_evaluations = 0  # a count, for tests

    def reset(self) -> None:
        """Forgets the previous run's exit."""
        self.exit = None

    def check(self, context) -> dict | None:
        """For a loop that samples the state rather than integrating it: the
        exit entry (as `exit`, which it also sets) when the robot at
        `context` is not strictly inside F (the witness's level <= 0), else
        None."""
        if self._least_clearance(context) > 0.0:
            return None
        self._on_exit(context, None)
        return self.exit

    def end_effector(self, context) -> np.ndarray:
        """p_WE = f(q) at `context` (this system's context)."""
        q = self._state_port.Eval(context)[: self._nq]
        if self._robot_points is not None:
            return self._robot_points(q)
        return self._kinematics.forward(q)

    def least_clearance(self, p) -> tuple[float, int]:
        """(min_i c_i(p), i) at the task point p, the wall being i = 0."""
        least, index = float_kernel.least_clearance(p, *self._circles)
        return float(least), int(index)

    def points(self, context) -> np.ndarray:
        """The robot's points (end effector first) at `context` (ShapeWorld)."""
        q = self._state_port.Eval(context)[: self._nq]
        if self._robot_points is not None:
            return self._robot_points(q)
        self._plant.SetPositions(self._plant_context, q)
        return self._points.positions(self._plant_context)

    def least_level(self, points) -> tuple[float, int]:
        """(the least factor level, its pair's index in world.pairs) at the
        robot's points (ShapeWorld)."""
        least, index = float_kernel.least_pair_level(points, *self._pair_arrays[:-1])
        return float(least), int(index)

    def least_limit_margin(self, q) -> tuple[float, int, str]:
        """(min over the limits of min(q_i - lower, upper - q_i), the limit's
        index in world.joint_limits, "lower" or "upper"); (inf, -1, "") for a
        world without joint limits."""
        if not self._limits:
            return math.inf, -1, ""
        positions = np.asarray(q)[self._limit_index]
        below = positions - self._limit_lower
        above = self._limit_upper - positions
        margins = np.minimum(below, above)
        m = int(np.argmin(margins))
        return float(margins[m]), m, "lower" if below[m] <= above[m] else "upper"

    def _least_clearance(self, context) -> float:
        self.witness_evaluations += 1
        if self._points is not None:
            level = self.least_level(self.points(context))[0]
            if self._limits:
                q = self._state_port.Eval(context)[: self._nq]
                level = min(level, self.least_limit_margin(q)[0])
            return level
        return self.least_clearance(self.end_effector(context))[0]

    def _on_exit(self, context, event):
        t = context.get_time()
        if self._points is not None:
            points = self.points(context)
            level, index = self.least_level(points)
            q = self._state_port.Eval(context)[: self._nq]
            margin, limit, side = self.least_limit_margin(q)
            if margin < level:
                name = self._limits[limit].name
                self.exit = {
                    "time": float(t),
                    "obstacle": "joint_limit",
                    "position": [float(x) for x in points[0]],
                    "joint": name,
                    "limit": side,
                }
                return EventStatus.ReachedTermination(
                    self, f"joint {name!r} reached its {side} limit at t = {t:.6f} s"
                )
            pair = self._world.pairs[index]
            what = (
                "the end effector"
                if pair.point == 0
                else f"collision sphere {pair.point - 1}"
            )
            self.exit = {
                "time": float(t),
                "obstacle": "boundary" if pair.shape == 0 else pair.shape - 1,
                "position": [float(x) for x in points[pair.point]],
                "sphere": "end_effector" if pair.point == 0 else pair.point - 1,
            }
            return EventStatus.ReachedTermination(
                self, f"{what} left F at t = {t:.6f} s"
            )
        p = self.end_effector(context)
        index = self.least_clearance(p)[1]
        self.exit = {
            "time": float(t),
            "obstacle": "boundary" if index == 0 else index - 1,
            "position": [float(x) for x in p],
        }
        return EventStatus.ReachedTermination(
            self, f"the end effector left F at t = {t:.6f} s"
        )

    def DoGetWitnessFunctions(self, context):
        return [self._witness]
