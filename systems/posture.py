"""The posture rule: one joint position per task point for a redundant arm.

An arm with more joints than task coordinates (nq = n > d, the Panda's 7
against 3) reaches each point x of a task-space path with a family of
postures. The rule picks the one nearest a rest posture q_rest in a weighted
norm,

    minimise  1/2 sum_i w_i (q_i - q_rest,i)^2   subject to   f(q) = x,

as a local solution, continued along the path from a seed. Its first-order
(KKT) conditions, with multipliers mu in R^d, are

    F(q, mu) = [ W (q - q_rest) - J(q)^T mu ]  = 0,    W = diag(w),
               [ f(q) - x                   ]

solved by Newton's method in (q, mu) with the KKT matrix

    K = [ A   -J^T ],    A = W - sum_k mu_k H_k(q),
        [ J     0  ]

(H_k the Hessian of f_k). A solution is a minimum, not a saddle, when A
reduced to the null space of J is positive definite; with J of full rank
that also makes K invertible. Along a path x = phi_x(r), differentiating
F(q(r), mu(r)) = 0 once and twice gives

    K [q'; mu']   = [0; phi_x'],
    K [q''; mu''] = [2 sum_k mu_k' H_k q' + sum_k mu_k T_k[q', q'];
                     phi_x'' - Jdot(q, q') q'],

with T_k[q', q'] the gradient in q of D^2 f_k(q)[q', q'] (q' fixed): the
third derivatives of f, exact through AutoDiffXd of the plant's bias
acceleration (systems.kinematics.PlantKinematics.third_derivative_times).
For nq = d the null space is empty, J q = ... alone fixes q', and the rule
is the inverse kinematics (the tests compare the two).
"""

from dataclasses import dataclass

import numpy as np

from systems.kinematics import IKError, PlantKinematics

_SINGULAR_RATIO = 1e-9
"""J is singular where its smallest singular value is below this fraction of
its largest; the reduced Hessian where its least eigenvalue is below this
fraction of the weights' largest."""

_MAX_HALVINGS = 30


@dataclass(frozen=True)
class PostureRule:
    """The rest posture and the weights of the posture rule.

    Attributes:
        rest: q_rest, shape (n,).
        weights: w_i > 0, shape (n,).
    """

    rest: np.ndarray
    weights: np.ndarray

    @classmethod
    def make(cls, rest, weights=None) -> "PostureRule":
        """A rule from sequences; weights default to all 1.

        Raises:
            ValueError: the sizes differ, an entry is not finite, or a
                weight is not positive.
        """
        rest = np.array(rest, dtype=float).reshape(-1)
        weights = (
            np.ones(rest.size)
            if weights is None
            else np.array(weights, dtype=float).reshape(-1)
        )
        if weights.size != rest.size:
            raise ValueError(
                f"the posture weights have {weights.size} entries but the rest "
                f"posture has {rest.size}"
            )
        if not (np.all(np.isfinite(rest)) and np.all(np.isfinite(weights))):
            raise ValueError("the rest posture and the weights must be finite")
        if not np.all(weights > 0.0):
            raise ValueError(f"every posture weight must be positive, got {weights}")
        rest.setflags(write=False)
        weights.setflags(write=False)
        return cls(rest=rest, weights=weights)


def least_squares_multipliers(jacobian: np.ndarray, gradient: np.ndarray):
    """mu minimising ||gradient - J^T mu||: the multipliers at a seed, and
    the exact ones at a solution (where gradient is in the range of J^T)."""
    return np.linalg.lstsq(jacobian.T, gradient, rcond=None)[0]


def _show(array) -> list:
    return np.round(np.asarray(array, dtype=float), 6).tolist()


class PostureSolver:
    """The posture rule on a model: solutions and their derivatives."""

    def __init__(self, kinematics: PlantKinematics, rule: PostureRule):
        """
        Args:
            kinematics: x = f(q) with nq >= d.
            rule: its rest posture and weights, of size nq.

        Raises:
            ValueError: the rule's size is not nq.
        """
        if rule.rest.size != kinematics.num_positions:
            raise ValueError(
                f"the posture rule has {rule.rest.size} entries but the model "
                f"has {kinematics.num_positions} joints"
            )
        self.kinematics = kinematics
        self.rule = rule
        # (q bytes, J, H) of the last kkt_matrix: a solve's check and the
        # derivatives at its solution ask for the same q. Read-only arrays.
        self._last_jacobians = None

    def kkt_residual(self, q, mu, x) -> np.ndarray:
        """F(q, mu) for the target x, shape (n + d,)."""
        kin, rule = self.kinematics, self.rule
        f, J = kin.forward_and_jacobian(q)
        return np.concatenate(
            [rule.weights * (q - rule.rest) - J.T.dot(mu), f - np.asarray(x)]
        )

    def multipliers(self, q) -> np.ndarray:
        """The least-squares multipliers at q."""
        J = self.kinematics.jacobian(q)
        return least_squares_multipliers(J, self.rule.weights * (q - self.rule.rest))

    def kkt_matrix(self, q, mu) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(K, J, H) at (q, mu)."""
        J, H = self._jacobian_and_hessians(q)
        A = np.diag(self.rule.weights) - np.einsum("k,kim->im", mu, H)
        n, d = J.shape[1], J.shape[0]
        K = np.zeros((n + d, n + d))
        K[:n, :n] = A
        K[:n, n:] = -J.T
        K[n:, :n] = J
        return K, J, H

    def _jacobian_and_hessians(self, q) -> tuple[np.ndarray, np.ndarray]:
        """(J(q), H(q)), kept for the last q asked (read-only arrays)."""
        key = np.asarray(q, dtype=float).tobytes()
        last = self._last_jacobians
        if last is not None and last[0] == key:
            return last[1], last[2]
        J = self.kinematics.jacobian(q)
        H = self.kinematics.hessians(q)
        J.setflags(write=False)
        H.setflags(write=False)
        self._last_jacobians = (key, J, H)
        return J, H

    def check_minimum(self, q, mu) -> None:
        """Raises IKError unless q is a regular local minimum of the rule:
        J of full rank, and A reduced to J's null space positive definite."""
        K, J, _ = self.kkt_matrix(q, mu)
        n, d = J.shape[1], J.shape[0]
        _, s, vt = np.linalg.svd(J)
        if not s[-1] > _SINGULAR_RATIO * s[0]:
            raise IKError(
                f"the posture at q = {_show(q)} meets a singular Jacobian "
                f"(smallest singular value {s[-1]:.3g}, largest {s[0]:.3g})"
            )
        if n == d:
            return
        Z = vt[d:].T
        reduced = Z.T @ K[:n, :n] @ Z
        least = float(np.linalg.eigvalsh(0.5 * (reduced + reduced.T))[0])
        threshold = _SINGULAR_RATIO * float(np.max(self.rule.weights))
        if least < -threshold:
            raise IKError(
                f"the posture at q = {_show(q)} is a saddle of the posture rule, "
                f"not a minimum (the reduced Hessian's least eigenvalue is "
                f"{least:.3g})"
            )
        if not least > threshold:
            raise IKError(
                f"the posture rule's KKT matrix is singular at q = {_show(q)} "
                f"(the reduced Hessian's least eigenvalue is {least:.3g})"
            )

    def solve(
        self, x, guess, *, tolerance: float = 1e-12, max_iterations: int = 50
    ) -> tuple[np.ndarray, np.ndarray]:
        """(q, mu): the posture rule's solution at x by Newton's method in
        (q, mu) from q = guess and its least-squares multipliers.

        Each Newton step is halved (up to 30 times) until ||F|| decreases.
        Converged when ||f(q) - x|| <= tolerance * max(1, ||x||) and the
        stationarity residual ||W (q - q_rest) - J^T mu|| is at most
        tolerance * max(1, ||W (q - q_rest)||).

        Raises:
            IKError: no convergence, a singular J or KKT matrix, or a saddle.
        """
        x = np.asarray(x, dtype=float)
        q = np.array(guess, dtype=float)
        if np.linalg.norm(self.kinematics.forward(q) - x) > 1e-6 * max(
            1.0, float(np.linalg.norm(x))
        ):
            # Far from f(q) = x, Newton on the KKT system can wander: start
            # from the guess projected onto the constraint (least-norm Newton).
            q = self.kinematics.inverse(x, q, tolerance=tolerance)
        mu = self.multipliers(q)
        n = q.size
        position_scale = tolerance * max(1.0, float(np.linalg.norm(x)))

        def converged(F):
            gradient = self.rule.weights * (q - self.rule.rest)
            stationarity = tolerance * max(1.0, float(np.linalg.norm(gradient)))
            return (
                np.linalg.norm(F[n:]) <= position_scale
                and np.linalg.norm(F[:n]) <= stationarity
            )

        F = self.kkt_residual(q, mu, x)
        norm = float(np.linalg.norm(F))
        for _ in range(int(max_iterations)):
            if converged(F):
                self.check_minimum(q, mu)
                return q, mu
            K, J, _ = self.kkt_matrix(q, mu)
            try:
                step = np.linalg.solve(K, -F)
            except np.linalg.LinAlgError:
                self.check_minimum(q, mu)  # raises with the reason
                raise IKError(
                    f"the posture rule's KKT matrix is singular at q = {_show(q)}"
                ) from None
            for _ in range(_MAX_HALVINGS + 1):
                trial_q, trial_mu = q + step[:n], mu + step[n:]
                trial_F = self.kkt_residual(trial_q, trial_mu, x)
                trial_norm = float(np.linalg.norm(trial_F))
                if trial_norm < norm:
                    break
                step *= 0.5
            else:
                if converged(F):
                    break
                raise IKError(
                    f"the posture rule for x = {_show(x)} stalled at q = "
                    f"{_show(q)} with the KKT residual {norm:.3g} (is x out of "
                    "reach?)"
                )
            q, mu, F, norm = trial_q, trial_mu, trial_F, trial_norm
        if converged(F):
            self.check_minimum(q, mu)
            return q, mu
        raise IKError(
            f"the posture rule for x = {_show(x)} did not converge in "
            f"{int(max_iterations)} iterations (KKT residual {norm:.3g})"
        )

    def derivatives(self, q, dx, ddx=None):
        """(q', mu') and, with ddx, (q'', mu'') along a path through x(r) =
        f(q) with x' = dx and x'' = ddx, at a solution q (the module's
        formulas; mu from least squares, exact at a solution).

        Returns:
            (dq, dmu) or (dq, dmu, ddq, ddmu).
        """
        kin = self.kinematics
        mu = self.multipliers(q)
        K, J, H = self.kkt_matrix(q, mu)
        n = J.shape[1]
        first = np.linalg.solve(K, np.concatenate([np.zeros(n), dx]))
        dq, dmu = first[:n], first[n:]
        if ddx is None:
            return dq, dmu
        top = 2.0 * np.einsum("k,kim,m->i", dmu, H, dq)
        top += kin.third_derivative_times(q, dq).T.dot(mu)
        bottom = np.asarray(ddx) - kin.jacobian_dot_times(q, dq)
        second = np.linalg.solve(K, np.concatenate([top, bottom]))
        return dq, dmu, second[:n], second[n:]
