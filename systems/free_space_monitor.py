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
"""

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import (
    EventStatus,
    LeafSystem,
    PublishEvent,
    WitnessFunctionDirection,
)

from systems import float_kernel
from systems.kinematics import PlantKinematics
from systems.navigation_function import SphereWorld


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
            summary.json ``collision`` entry. Call reset() before each run.
    """

    def __init__(
        self, plant: MultibodyPlant, end_effector_frame: str, world: SphereWorld
    ):
        """
        Args:
            plant: the finalized plant whose state the port receives.
            end_effector_frame: the frame whose origin is the end effector.
            world: the workspace F, of dimension d.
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
        self._world = world
        self._circles = (
            np.ascontiguousarray(world.centers),
            np.ascontiguousarray(world.signs),
            np.ascontiguousarray(world.radii),
        )
        self._witness = self.MakeWitnessFunction(
            "the end effector leaves F",
            WitnessFunctionDirection.kPositiveThenNonPositive,
            self._least_clearance,
            PublishEvent(self._on_exit),
        )
        self.exit = None

    def reset(self) -> None:
        """Forgets the previous run's exit."""
        self.exit = None

    def end_effector(self, context) -> np.ndarray:
        """p_WE = f(q) at `context` (this system's context)."""
        q = self._state_port.Eval(context)[: self._nq]
        return self._kinematics.forward(q)

    def least_clearance(self, p) -> tuple[float, int]:
        """(min_i c_i(p), i) at the task point p, the wall being i = 0."""
        least, index = float_kernel.least_clearance(p, *self._circles)
        return float(least), int(index)

    def _least_clearance(self, context) -> float:
        return self.least_clearance(self.end_effector(context))[0]

    def _on_exit(self, context, event):
        p = self.end_effector(context)
        index = self.least_clearance(p)[1]
        t = context.get_time()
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
