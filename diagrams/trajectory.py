"""The logged signals of a run: what figures, summaries and studies read."""

from dataclasses import dataclass

import numpy as np


@dataclass
class Trajectory:
    """The logged signals of a run: one row per integrator step, and rows
    from the dense output inside steps longer than 1 ms.

    Attributes:
        t: times [s], shape (N,).
        q, v: joint positions and velocities, shape (N, n).
        p_WE, speed: end-effector position (N, d) [m], the first d world
            coordinates of the end-effector frame, and ||xdot|| (N,) [m/s].
        torque: torque applied to the plant, shape (N, n) [N m].
        W, g: k U and g, shape (N,).
        r, rdot, v_path: path parameter, its rate and v(r), shape (N,).
        phi, phi_dot: reference phi(r) and phi'(r) rdot, shape (N, n).
        clearance: distance to the wall and each obstacle, shape (N, l) [m].
    """

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    p_WE: np.ndarray
    speed: np.ndarray
    torque: np.ndarray
    W: np.ndarray
    g: np.ndarray
    r: np.ndarray
    rdot: np.ndarray
    v_path: np.ndarray
    phi: np.ndarray
    phi_dot: np.ndarray
    clearance: np.ndarray

    @property
    def tracking_error(self) -> np.ndarray:
        """||q - phi(r)|| [rad], shape (N,)."""
        return np.linalg.norm(self.q - self.phi, axis=1)
