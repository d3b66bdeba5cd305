"""Smooth Coulomb friction at the joints, for the plant's applied forces.

The experiment of Section 5 ran on a real arm with Coulomb friction, which
the controller compensated. This system adds such friction to a simulated
plant (off unless coefficients are given); the controller's compensation
term is :func:`coulomb_friction_force` with the sign flipped.
"""

import sys

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.systems.framework import LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem


def coulomb_friction_force(v, coefficients, smoothing_velocity: float):
    """tau_f = -c tanh(v / v_s): Coulomb friction with a smooth sign.

    Args:
        v: joint velocities, shape (n,), float or AutoDiffXd.
        coefficients: friction torque magnitudes c >= 0 per joint [N m].
        smoothing_velocity: v_s > 0 [rad/s]; |tau_f| reaches 76 % of c at
            |v| = v_s.

    Returns:
        The friction generalized force, shape (n,).
    """
    return -np.asarray(coefficients) * np.tanh(v / smoothing_velocity)


# The scope given: otherwise pydrake finds this module with inspect.stack(),
# which reads every frame's source (about 13 ms at import).
@TemplateSystem.define(
    "CoulombFriction_", T_list=[float, AutoDiffXd], scope=sys.modules[__name__]
)
def CoulombFriction_(T):
    class Impl(LeafSystem_[T]):
        """Joint Coulomb friction tau_f = -c tanh(v / v_s) of the plant state.

        .. pydrake_system::

            name: CoulombFriction
            input_ports:
            - state
            output_ports:
            - generalized_force
        """

        def _construct(
            self,
            num_positions: int,
            coefficients,
            smoothing_velocity: float = 0.01,
            converter=None,
        ):
            """
            Args:
                num_positions: nq; the input is (q, v) with nv = len(coefficients).
                coefficients: c per joint [N m].
                smoothing_velocity: v_s [rad/s].
            """
            LeafSystem_[T].__init__(self, converter)
            self._init_args = (num_positions, coefficients, smoothing_velocity)
            self._nq = num_positions
            self._coefficients = np.asarray(coefficients, dtype=float)
            self._smoothing_velocity = float(smoothing_velocity)
            nv = self._coefficients.size
            self._state_port = self.DeclareVectorInputPort("state", num_positions + nv)
            self.DeclareVectorOutputPort("generalized_force", nv, self._calc_force)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, *other._init_args, converter=converter)

        def _calc_force(self, context, output):
            v = self._state_port.Eval(context)[self._nq :]
            output.SetFromVector(
                coulomb_friction_force(v, self._coefficients, self._smoothing_velocity)
            )

    return Impl


CoulombFriction = CoulombFriction_[None]
