"""Timing primitives shared by the benchmark, compare and the QP study: a
timed closed-loop run's record and the cost of one controller evaluation.

A batch-timed figure is the best batch (timeit's convention: the one least
disturbed by other processes).
"""

import time
from dataclasses import dataclass

import numpy as np


@dataclass
class ClosedLoopRun:
    """One timed simulation.

    Attributes:
        wall_time_s: wall time of Simulator.Initialize and AdvanceTo [s].
        steps: integrator steps taken.
        t: logged times, shape (N,).
        x: logged plant state (q, v), shape (N, nq + nv).
        reference: logged (phi, phi_dot) of our controller, shape (N, 2 n),
            or None for the C++ twin.
        g_r: logged controller state (g, r), shape (N, 2), or None.
    """

    wall_time_s: float
    steps: int
    t: np.ndarray
    x: np.ndarray
    reference: np.ndarray | None = None
    g_r: np.ndarray | None = None

    @classmethod
    def from_trajectory(cls, trajectory) -> "ClosedLoopRun":
        """The logged states of a run_scenario Trajectory (no timing)."""
        return cls(
            wall_time_s=0.0,
            steps=0,
            t=trajectory.t,
            x=np.hstack([trajectory.q, trajectory.v]),
            g_r=np.column_stack([trajectory.g, trajectory.r]),
        )


def best_microseconds(loop, calls: int, batches: int) -> float:
    """Microseconds per call: the best of `batches` timings of loop().

    loop() makes `calls` calls. The best batch is the one least disturbed by
    other processes (timeit's convention); a first call warms up.
    """
    loop()
    timings = []
    for _ in range(batches):
        start = time.perf_counter()
        loop()
        timings.append(time.perf_counter() - start)
    return 1e6 * min(timings) / calls


def controller_evaluation_us(
    run: ClosedLoopRun,
    controller,
    samples: int,
    batches: int,
    *,
    with_force: bool = True,
) -> float:
    """Microseconds for generalized_force plus time derivatives at one context.

    The input, time and state come from `samples` logged samples of `run`,
    a new one on every call, so that no cache entry survives between calls.
    The cost of writing them into the context is measured alone and removed.
    With with_force=False, the time derivatives alone (what an integrator stage
    needs behind a zero-order hold).
    """
    context = controller.CreateDefaultContext()
    state_port = controller.get_input_port()
    force_port = controller.GetOutputPort("generalized_force")
    indices = np.linspace(0, run.t.size - 1, min(samples, run.t.size)).astype(int)
    inputs = [(run.t[i], run.x[i], run.g_r[i]) for i in indices]

    def write_inputs():
        for t, x, g_r in inputs:
            state_port.FixValue(context, x)
            context.SetTime(t)
            context.SetContinuousState(g_r)

    def write_inputs_and_evaluate():
        for t, x, g_r in inputs:
            state_port.FixValue(context, x)
            context.SetTime(t)
            context.SetContinuousState(g_r)
            if with_force:
                force_port.Eval(context)
            controller.EvalTimeDerivatives(context)

    n = len(inputs)
    return best_microseconds(write_inputs_and_evaluate, n, batches) - best_microseconds(
        write_inputs, n, batches
    )
