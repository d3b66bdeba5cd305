"""The controller of a sampled loop: one torque per measured state.

On a robot the state arrives as samples x_k = (q_k, qdot_k) at t_k (a status
message each), and a torque command answers each. The controller's own
continuous state z (the velocity filter's output, when there is one, and
(g, r) of (28) and (34)) is then integrated from sample to sample by Heun's
method (the explicit trapezoidal rule), with the derivative f(z, x) of the
very controller diagram the continuous-time loop uses:

    z~_k = z_k-1 + h_k f(z_k-1, x_k-1)                   (predictor)
    z_k  = z_k-1 + h_k / 2 (f(z_k-1, x_k-1) + f(z~_k, x_k)),   h_k = t_k - t_k-1.

The corrector needs the measurement at the end of the step, x_k, which has
just arrived. The torque answering x_k is u_k = u(z~_k, x_k), from the one
evaluation at the predictor that the corrector needs anyway, so that a
single evaluation of the controller stands between a sample's arrival and
its torque. The second evaluation, f(z_k, x_k) for the next step's
predictor, comes after the torque is out (complete_step), or else at the
start of the next update: the same numbers either way. z~_k - z_k =
h_k / 2 (f(z_k-1, x_k-1) - f(z~_k, x_k)) is O(h^2), as is the method's global
error against the continuous integration of z with the measured x(t), so
the torque keeps the method's second order (the documentation gives the
measured error).

The command then leaves gravity to the robot, as drivers in torque mode
expect, and scales the law's torque in over a ramp-in (command_torque).
"""

from typing import NamedTuple

import numpy as np
from pydrake.systems.framework import BasicVector, EventStatus, LeafSystem

_COUNT, _TIME, _KNOWN = 0, 1, 2
"""The discrete state's first entries: samples so far, t_k, and whether
f(z_k, x_k) is known (1.0) or not yet evaluated (0.0)."""


class _StateSlices(NamedTuple):
    """Where z_k, f(z_k, x_k), u_k and x_k lie in the discrete state."""

    z: slice
    f: slice
    u: slice
    x: slice

    @classmethod
    def make(cls, nz: int, nu: int, nx: int) -> "_StateSlices":
        ends = np.cumsum([_KNOWN + 1, nz, nz, nu, nx]).tolist()
        return cls(*(slice(a, b) for a, b in zip(ends[:-1], ends[1:], strict=True)))


def heun_step(z, f_previous, h: float, derivative) -> np.ndarray:
    """z_k from z_k-1 by the explicit trapezoidal rule.

    Args:
        z: z_k-1.
        f_previous: f(z_k-1, x_k-1).
        h: t_k - t_k-1 [s].
        derivative: z -> f(z, x_k).
    """
    predictor = z + h * f_previous
    return z + 0.5 * h * (f_previous + derivative(predictor))


def ramp_scale(t: float, ramp_in_time: float) -> float:
    """The ramp-in's scale of the law's torque at t [s] after the first
    sample: t / ramp_in_time, at most 1 (1 for no ramp-in)."""
    if not ramp_in_time > 0.0:
        return 1.0
    return min(1.0, max(0.0, t / ramp_in_time))


def command_torque(u, tau_g, scale: float, *, includes_gravity: bool) -> np.ndarray:
    """The torque command for the law's torque u at a sample.

    u compensates gravity (it contains -tau_g(q), systems.
    path_tracking_controller.generalized_force). The joint torque the robot
    applies is its own gravity compensation -tau_g plus the command (a
    command without gravity), or the command itself; either way it is

        -tau_g + scale (u + tau_g),

    the law's torque once scale = 1, and gravity compensation alone (what
    the robot applies before the first command) at scale = 0.
    """
    without_gravity = scale * (np.asarray(u) + np.asarray(tau_g))
    return without_gravity - tau_g if includes_gravity else without_gravity


def first_beyond(values, limits) -> int | None:
    """The first index where |values| exceeds limits, or None."""
    over = np.nonzero(np.abs(values) > limits)[0]
    return int(over[0]) if over.size else None


class SampledController(LeafSystem):
    """The controller diagram's state advanced one Heun step per sample.

    .. pydrake_system::

        name: SampledController
        input_ports:
        - estimated_state
        - sample_time
        output_ports:
        - generalized_force
        - controller_state

    A forced discrete update (``ExecuteForcedEvents``) takes the sample x_k
    at ``sample_time`` t_k [s]: it completes the step from the previous
    sample (none for the first, whose state is `initial_state`), then holds
    u_k = u(z~_k, x_k) on ``generalized_force`` (z~_k = z_k for the first
    sample) and z_k on ``controller_state``. It evaluates the wrapped
    diagram in a context of its own (controller_context): at (z~_k, x_k)
    after the update, at (z_k, x_k) after complete_step.
    """

    def __init__(self, controller_diagram, initial_state):
        """
        Args:
            controller_diagram: a diagram with the input port
                ``estimated_state`` (q, qdot), the output port
                ``generalized_force``, and continuous state only (the filter
                and the controller of diagrams.path_tracking).
            initial_state: z at the first sample.
        """
        super().__init__()
        self._diagram = controller_diagram
        self._context = controller_diagram.CreateDefaultContext()
        self._input = controller_diagram.GetInputPort("estimated_state")
        self._force = controller_diagram.GetOutputPort("generalized_force")
        nx = self._input.size()
        nu = self._force.size()
        nz = self._context.num_continuous_states()
        # the input is fixed once and then written in place (FixValue
        # allocates)
        self._fixed_input = self._input.FixValue(self._context, np.zeros(nx))
        self._slices = _StateSlices.make(nz, nu, nx)
        self.DeclareVectorInputPort("estimated_state", nx)
        self.DeclareVectorInputPort("sample_time", 1)
        # [samples so far, t_k, f known, z_k, f(z_k, x_k) once known, u_k, x_k]
        self._state = self.DeclareDiscreteState(self._slices.x.stop)
        self._initial = np.asarray(initial_state, dtype=float).copy()
        self.DeclareForcedDiscreteUpdateEvent(self._update)
        self.DeclareVectorOutputPort("generalized_force", nu, self._calc_force)
        self.DeclareVectorOutputPort("controller_state", nz, self._calc_z)

    def set_initial_state(self, initial_state) -> None:
        """z at the first sample (before any update of a context)."""
        self._initial = np.asarray(initial_state, dtype=float).copy()

    @property
    def controller_context(self):
        """The wrapped diagram's context of the last evaluation: at
        (z~_k, x_k) after an update, at (z_k, x_k) after complete_step."""
        return self._context

    def complete_step(self, context) -> None:
        """Evaluates f(z_k, x_k), which the next sample's predictor needs,
        unless it is known (the first sample's update knows it); afterwards
        controller_context is at (z_k, x_k). A loop calls it once the torque
        is out; an update that finds it not done does it first."""
        state = context.get_mutable_discrete_state(0)
        values = state.get_value()
        if values[_COUNT] == 0 or values[_KNOWN] == 1.0:
            return
        values = values.copy()
        values[self._slices.f] = self._last_derivative(values)
        values[_KNOWN] = 1.0
        state.set_value(values)

    def _last_derivative(self, values) -> np.ndarray:
        """f(z_k, x_k) of the stored sample k, evaluated if not known."""
        where = self._slices
        if values[_KNOWN] == 1.0:
            return values[where.f]
        return self._evaluate(values[where.z], values[where.x], values[_TIME])

    def _evaluate(self, z, x, t):
        context = self._context
        context.SetTime(t)
        context.SetContinuousState(z)
        self._fixed_input.GetMutableData().get_mutable_value().SetFromVector(x)
        return self._diagram.EvalTimeDerivatives(context).CopyToVector()

    def _update(self, context, discrete_state):
        x = self.get_input_port(0).Eval(context)
        t = float(self.get_input_port(1).Eval(context)[0])
        previous = context.get_discrete_state(0).get_value()
        count = previous[_COUNT]
        if count == 0:
            z = self._initial
            f = self._evaluate(z, x, t)
            known = 1.0
        else:
            at_predictor = []  # f(z~_k, x_k), the one evaluation before u_k

            def derivative(predictor):
                at_predictor.append(self._evaluate(predictor, x, t))
                return at_predictor[0]

            z = heun_step(
                previous[self._slices.z],
                self._last_derivative(previous),
                t - previous[_TIME],
                derivative,
            )
            f, known = at_predictor[0], 0.0
        u = self._force.Eval(self._context)
        discrete_state.get_mutable_vector(0).set_value(
            np.concatenate([[count + 1, t, known], z, f, u, x])
        )
        return EventStatus.Succeeded()

    def _calc_force(self, context, output: BasicVector):
        output.SetFromVector(context.get_discrete_state(0).get_value()[self._slices.u])

    def _calc_z(self, context, output: BasicVector):
        output.SetFromVector(context.get_discrete_state(0).get_value()[self._slices.z])
