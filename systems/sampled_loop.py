"""Stability of the controller behind a zero-order hold and a velocity filter.

Theorem 1 is about the continuous-time loop. On hardware (Section 5) the
torque is held for a sample period T and qdot is estimated by a first-order
filter 1/(tau s + 1). Linearised at a frozen target (path speed 0, qbar = 0,
gravity cancelled), (1) with (19) is

    M qbar_ddot + D qbar_dot = u,    u = -K qbar(t_k) - D1 v_f(t_k),
    tau v_f_dot = qbar_dot - v_f     (v_f = qbar_dot when tau = 0),

with K = k Hess U the navigation function's stiffness there and u held on
[t_k, t_k + T). Over one period the state z = (qbar, qbar_dot, v_f) maps by
z_k+1 = (Phi - Gamma F) z_k, with Phi = exp(A T), Gamma = int_0^T exp(A s) B ds
and u_k = -F z_k. The held loop is unstable when the spectral radius of
Phi - Gamma F reaches 1: gains that large make a run leave F through the
hold, although the continuous-time loop cannot.
"""

import numpy as np


def expm(a: np.ndarray) -> np.ndarray:
    """The matrix exponential, by scaling and squaring of a Taylor series.

    Accurate to a few units of 1e-16 relative for the small matrices here:
    the series is summed for ||a / 2^s|| <= 0.5, where 20 terms leave a
    remainder below 0.5^21 / 21!.
    """
    norm = np.linalg.norm(a, 1)
    squarings = max(0, int(np.ceil(np.log2(norm / 0.5)))) if norm > 0.5 else 0
    scaled = a / 2.0**squarings
    result = np.eye(a.shape[0])
    term = np.eye(a.shape[0])
    for j in range(1, 21):
        term = term @ scaled / j
        result = result + term
    for _ in range(squarings):
        result = result @ result
    return result


def held_loop_spectral_radius(
    *,
    M: np.ndarray,
    D: np.ndarray,
    D1: np.ndarray,
    stiffness: np.ndarray,
    sample_period: float,
    filter_time_constant: float = 0.0,
) -> float:
    """The spectral radius of the held loop's one-period map at a target.

    Args:
        M: the mass matrix at the target, (n, n).
        D: the joint damping, (n, n).
        D1: the damping gain of (19), (n, n).
        stiffness: K = k Hess U at the target, (n, n).
        sample_period: T > 0 [s].
        filter_time_constant: tau >= 0 [s]; 0 feeds back the true qdot.

    Returns:
        rho; the held loop is stable at the target when rho < 1.
    """
    n = M.shape[0]
    Minv = np.linalg.inv(M)
    zero, eye = np.zeros((n, n)), np.eye(n)
    if filter_time_constant > 0.0:
        tau = filter_time_constant
        A = np.block(
            [
                [zero, eye, zero],
                [zero, -Minv @ D, zero],
                [zero, eye / tau, -eye / tau],
            ]
        )
        B = np.vstack([zero, Minv, zero])
        F = np.hstack([stiffness, zero, D1])
    else:
        A = np.block([[zero, eye], [zero, -Minv @ D]])
        B = np.vstack([zero, Minv])
        F = np.hstack([stiffness, D1])
    size = A.shape[0]
    augmented = np.zeros((size + n, size + n))
    augmented[:size, :size] = A * sample_period
    augmented[:size, size:] = B * sample_period
    exponential = expm(augmented)
    Phi, Gamma = exponential[:size, :size], exponential[:size, size:]
    return float(np.max(np.abs(np.linalg.eigvals(Phi - Gamma @ F))))
