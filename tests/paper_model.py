"""The paper's closed-form model of the two-link arm (Example 1), for tests.

Independent of Drake: tests compare the URDF-loaded plant and the controller
against these formulas.
"""

import numpy as np

M1, M2 = 12.0, 2.2
L1, L2 = 0.5, 0.5
I1, I2 = 1.0, 0.15
S2 = 0.21
D = np.diag([0.75, 0.058])


def mass_matrix(q):
    c2 = np.cos(q[1])
    m12 = I2 + M2 * L1 * S2 * c2
    return np.array([[I1 + I2 + M2 * L1**2 + 2 * M2 * L1 * S2 * c2, m12], [m12, I2]])


def coriolis_matrix(q, qdot):
    h = M2 * L1 * S2 * np.sin(q[1])
    return np.array([[-h * qdot[1], -h * (qdot[0] + qdot[1])], [h * qdot[0], 0.0]])


def forward_kinematics(q):
    return np.array(
        [
            L1 * np.cos(q[0]) + L2 * np.cos(q[0] + q[1]),
            L1 * np.sin(q[0]) + L2 * np.sin(q[0] + q[1]),
        ]
    )


def jacobian(q):
    s1, c1 = np.sin(q[0]), np.cos(q[0])
    s12, c12 = np.sin(q[0] + q[1]), np.cos(q[0] + q[1])
    return np.array([[-L1 * s1 - L2 * s12, -L2 * s12], [L1 * c1 + L2 * c12, L2 * c12]])
