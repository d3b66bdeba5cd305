"""Task-space kinematics and Newton inverse kinematics for any MultibodyPlant.

The task point is x = f(q): the first d coordinates (d = 2 or 3) of the
origin of a named frame E (the end effector) in the world frame W,

    x = f(q) = p_WE(q)[:d],    J(q) = df/dq,    Jdot(q, qdot) qdot,

for a model with at least as many positions as task coordinates (nq = nv >=
d; a redundant arm's path comes from a posture rule, systems/posture.py),
whose joints all have qdot = v (revolute, prismatic, planar, universal, screw), so
that the Jacobian with respect to v is df/dq. Section 5 of the paper needs
exactly this: the obstacles live in task space and reach joint space through
O_i(q) = O_xi(f(q)), and the joint-space path is phi = f^-1(phi_x) with
phi' = J^-1 phi_x' and phi'' = J^-1 (phi_x'' - Jdot(phi, phi') phi')
(PAPER_NOTES.md, "Joint-space path" and "Beyond the paper's arm").

Every evaluation accepts float arrays or arrays of AutoDiffXd. Floats are
computed on a private float clone of the plant, whose positions are written
only when q changes: the path code asks for f and J at one q in turn, and an
unchanged context keeps Drake's cached kinematics. AutoDiffXd arguments go to
an AutoDiffXd copy of the plant, made the first time one is passed.

Inverse kinematics (:meth:`PlantKinematics.inverse`) is Newton's method on
f(q) = x, with the step halved until the residual ||f(q) - x|| decreases. The
Newton step dq = J^-1 (x - f(q)) is a descent direction of ||f(q) - x||^2
wherever J is invertible (its directional derivative is -2 ||f(q) - x||^2),
so some halving always decreases the residual unless the residual is at the
rounding level of f, about eps ||x||. The stopping test is therefore relative
to the length scale max(1 m, ||x||): a residual below
tolerance * max(1 m, ||x||) is converged.
"""

import numbers

import numpy as np
from pydrake.autodiffutils import (
    AutoDiffXd,
    ExtractGradient,
    ExtractValue,
    InitializeAutoDiff,
)
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable, ModelInstanceIndex

# Joint types whose velocities are the time derivatives of their positions
# (so the Jacobian with respect to v is df/dq), with the coordinates that are
# angles. A quaternion floating joint (nq != nv) and the rpy joints (v is an
# angular velocity, not the rate of roll-pitch-yaw) are left out.
_ANGULAR_COORDINATES = {
    "revolute": (True,),
    "prismatic": (False,),
    "screw": (True,),
    "universal": (True, True),
    "planar": (False, False, True),
}

# J is treated as singular when its smallest singular value is below this
# fraction of its largest: a Newton step would then amplify the residual by
# more than 1e9 and carry no information beyond rounding.
_SINGULAR_RATIO = 1e-9

# The most halvings of one Newton step: 2^-30 ~ 1e-9 of a step, beyond which a
# residual that does not decrease is at its rounding floor or at a stationary
# point of ||f(q) - x|| (an unreachable target).
_MAX_HALVINGS = 30


class IKError(ValueError):
    """Newton's method did not find q with f(q) = x."""


class PlantKinematics:
    """x = f(q): the first `dimension` world coordinates of a frame's origin.

    Attributes:
        angular: bool, shape (nq,), read-only: True where q_i is an angle
            (revolute, screw and universal joints, a planar joint's heading),
            False where it is a length (prismatic joints, a planar joint's x
            and y).
    """

    def __init__(self, plant: MultibodyPlant, frame_name: str, dimension: int):
        """
        Args:
            plant: a finalized float MultibodyPlant with nq = nv >= dimension,
                whose joints are revolute, prismatic, planar, universal or
                screw joints. It is cloned; later changes to it are not seen.
            frame_name: the name of the end-effector frame E (unique in the
                plant).
            dimension: d, the number of world coordinates of E's origin that
                form x (2 for the X-Y plane, 3 for space).

        Raises:
            ValueError: dimension is not 2 or 3, the plant is not a finalized
                float plant, no (or more than one) frame has the name,
                nq != nv, nq < dimension, or a joint type is not supported.
        """
        if not isinstance(dimension, numbers.Integral) or dimension not in (2, 3):
            raise ValueError(f"dimension must be 2 or 3, got {dimension!r}")
        if not isinstance(plant, MultibodyPlant) or not plant.is_finalized():
            raise ValueError("plant must be a finalized MultibodyPlant_[float]")
        owners = [
            plant.GetModelInstanceName(ModelInstanceIndex(i))
            for i in range(plant.num_model_instances())
            if plant.HasFrameNamed(frame_name, ModelInstanceIndex(i))
        ]
        if len(owners) != 1:
            raise ValueError(
                f"the plant has no frame named {frame_name!r}"
                if not owners
                else f"the frame name {frame_name!r} is not unique: model "
                f"instances {owners} each have one"
            )
        nq, nv = plant.num_positions(), plant.num_velocities()
        if nq != nv:
            raise ValueError(
                f"the plant has {nq} positions but {nv} velocities; PlantKinematics "
                "needs nq = nv (no quaternion floating bodies)"
            )
        if nq < dimension:
            raise ValueError(
                f"the plant has {nq} positions but the task point has {dimension} "
                "coordinates; the kinematics needs at least one joint per task "
                "coordinate (nq >= dimension)"
            )
        angular = np.zeros(nq, dtype=bool)
        for index in plant.GetJointIndices():
            joint = plant.get_joint(index)
            if joint.num_positions() == 0:
                continue
            flags = _ANGULAR_COORDINATES.get(joint.type_name())
            if flags is None:
                raise ValueError(
                    f"joint {joint.name()!r} is a {joint.type_name()} joint; "
                    "PlantKinematics supports revolute, prismatic, planar, "
                    "universal and screw joints (those with qdot = v)"
                )
            start = joint.position_start()
            angular[start : start + joint.num_positions()] = flags
        angular.setflags(write=False)
        self.angular = angular

        frame_index = plant.GetFrameByName(frame_name).index()
        self._dimension = int(dimension)
        self._plant = plant.Clone()
        self._context = self._plant.CreateDefaultContext()
        self._frame = self._plant.get_frame(frame_index)
        self._world = self._plant.world_frame()
        self._frame_index = frame_index
        # The q and v last written into the float context, as lists of floats.
        self._q_set = None
        self._v_set = None
        # The AutoDiffXd copy (plant, context, frame, world), made when needed.
        self._autodiff = None
        # E's origin in E, as the (3, 1) column the Drake calls take.
        self._origin = np.zeros((3, 1))

    @property
    def num_positions(self) -> int:
        """nq, the number of generalized positions."""
        return self._plant.num_positions()

    @property
    def dimension(self) -> int:
        """d, the number of task coordinates."""
        return self._dimension

    def forward(self, q) -> np.ndarray:
        """x = f(q), shape (d,), float or AutoDiffXd like q."""
        plant, context, frame, world = self._model(q)
        p_WE = plant.CalcPointsPositions(context, frame, self._origin, world)
        return p_WE[: self._dimension, 0]

    def jacobian(self, q) -> np.ndarray:
        """J(q) = df/dq, shape (d, nq), float or AutoDiffXd like q."""
        plant, context, frame, world = self._model(q)
        return self._jacobian(plant, context, frame, world)

    def forward_and_jacobian(self, q) -> tuple[np.ndarray, np.ndarray]:
        """(f(q), J(q)) from one setting of the positions."""
        plant, context, frame, world = self._model(q)
        p_WE = plant.CalcPointsPositions(context, frame, self._origin, world)
        return p_WE[: self._dimension, 0], self._jacobian(plant, context, frame, world)

    def jacobian_dot_times(self, q, qdot) -> np.ndarray:
        """Jdot(q, qdot) qdot, shape (d,): the acceleration of x at qddot = 0.

        AutoDiffXd if either q or qdot is.
        """
        plant, context, frame, world = self._model(q, qdot)
        bias = plant.CalcBiasTranslationalAcceleration(
            context, JacobianWrtVariable.kV, frame, self._origin, world, world
        )
        return bias[: self._dimension, 0]

    def hessians(self, q) -> np.ndarray:
        """The second derivatives of f at a float q, shape (d, nq, nq):
        [k, i, m] is d^2 f_k / dq_i dq_m, exact (AutoDiffXd of J)."""
        q = _finite_vector(q, self.num_positions, "q")
        jacobian = self.jacobian(InitializeAutoDiff(q).reshape(-1))
        n = self.num_positions
        return _gradients(jacobian, n).reshape(self._dimension, n, n)

    def third_derivative_times(self, q, qdot) -> np.ndarray:
        """d/dq (D^2 f(q)[qdot, qdot]) at float q, qdot, shape (d, nq): row k
        is sum_ij d^3 f_k / dq_i dq_j dq_m qdot_i qdot_j, exact (AutoDiffXd
        of Jdot(q, qdot) qdot with qdot held fixed)."""
        q = _finite_vector(q, self.num_positions, "q")
        qdot = _finite_vector(qdot, self.num_positions, "qdot")
        bias = self.jacobian_dot_times(InitializeAutoDiff(q).reshape(-1), qdot)
        return _gradients(bias, self.num_positions)

    def singular_values(self, q) -> np.ndarray:
        """The singular values of J(q) (float), in descending order."""
        jacobian = self.jacobian(q)
        if jacobian.dtype == object:
            jacobian = ExtractValue(jacobian)
        return np.linalg.svd(jacobian, compute_uv=False)

    def inverse(
        self,
        x,
        guess,
        *,
        tolerance: float = 1e-12,
        max_iterations: int = 50,
    ) -> np.ndarray:
        """Solves f(q) = x by damped Newton's method from `guess`.

        Each iteration takes the Newton step dq = J(q)^-1 (x - f(q)) and halves
        it (up to 30 times) until ||f(q + dq) - x|| < ||f(q) - x||. The
        solution is the one Newton reaches from `guess`: a guess near the wanted
        branch selects it, and angles are not wrapped.

        Args:
            x: the target point, shape (d,) [m].
            guess: the starting q, shape (nq,).
            tolerance: converged when ||f(q) - x|| <= tolerance * max(1, ||x||)
                (in metres): the residual relative to the larger of 1 m and
                ||x||, since rounding alone leaves a residual of order
                eps ||x||.
            max_iterations: the most Newton steps taken.

        Returns:
            q, shape (nq,), float.

        Raises:
            IKError: J is singular on the way (smallest singular value below
                1e-9 of the largest), no halving decreases the residual (x is
                out of reach, or the tolerance is below the rounding level), or
                max_iterations steps do not converge.
            ValueError: x or guess has the wrong shape or is not finite, or
                tolerance or max_iterations is not positive.
        """
        x = _finite_vector(x, self._dimension, "x")
        q = _finite_vector(guess, self.num_positions, "guess").copy()
        if not tolerance > 0.0 or not np.isfinite(tolerance):
            raise ValueError(f"tolerance must be positive, got {tolerance!r}")
        if int(max_iterations) != max_iterations or max_iterations < 1:
            raise ValueError(
                f"max_iterations must be a positive integer, got {max_iterations!r}"
            )
        threshold = tolerance * max(1.0, float(np.linalg.norm(x)))
        residual = x - self.forward(q)
        residual_norm = float(np.linalg.norm(residual))
        for _ in range(int(max_iterations)):
            if residual_norm <= threshold:
                return q
            u, s, vt = np.linalg.svd(self.jacobian(q))
            if not s[-1] > _SINGULAR_RATIO * s[0]:
                raise IKError(
                    f"inverse kinematics for x = {_show(x)} met a singular Jacobian "
                    f"at q = {_show(q)} (smallest singular value "
                    f"{s[-1]:.3g}, largest {s[0]:.3g}) with the residual "
                    f"{residual_norm:.3g} m"
                )
            # the least-norm step J^+ (x - f(q)); J^-1 (x - f(q)) for nq = d
            step = vt[: s.size].T @ ((u.T @ residual) / s)
            for _ in range(_MAX_HALVINGS + 1):
                trial = q + step
                trial_residual = x - self.forward(trial)
                trial_norm = float(np.linalg.norm(trial_residual))
                if trial_norm < residual_norm:
                    break
                step *= 0.5
            else:
                raise IKError(
                    f"inverse kinematics for x = {_show(x)} stalled at "
                    f"q = {_show(q)} with the residual {residual_norm:.3g} m, "
                    f"above the tolerance {threshold:.3g} m, which no step "
                    "along the Newton direction reduces (is x out of reach?)"
                )
            q, residual, residual_norm = trial, trial_residual, trial_norm
        if residual_norm <= threshold:
            return q
        raise IKError(
            f"inverse kinematics for x = {_show(x)} did not converge in "
            f"{int(max_iterations)} iterations: the last residual "
            f"{residual_norm:.3g} m is above the tolerance {threshold:.3g} m"
        )

    def _model(self, q, qdot=None):
        """(plant, context, frame, world) with q (and qdot) set, of q's type."""
        n = self.num_positions
        q = _vector(q, n, "q")
        qdot = None if qdot is None else _vector(qdot, n, "qdot")
        if q.dtype == object or (qdot is not None and qdot.dtype == object):
            plant, context, frame, world = self._autodiff_model()
            plant.SetPositions(context, q)
            if qdot is not None:
                plant.SetVelocities(context, qdot)
            return plant, context, frame, world
        # Writing a state invalidates Drake's cached kinematics, so write only
        # a value that differs from the one in the context.
        values = q.tolist()
        if values != self._q_set:
            self._plant.SetPositions(self._context, q)
            self._q_set = values
        if qdot is not None:
            values = qdot.tolist()
            if values != self._v_set:
                self._plant.SetVelocities(self._context, qdot)
                self._v_set = values
        return self._plant, self._context, self._frame, self._world

    def _autodiff_model(self):
        if self._autodiff is None:
            plant = self._plant.ToAutoDiffXd()
            self._autodiff = (
                plant,
                plant.CreateDefaultContext(),
                plant.get_frame(self._frame_index),
                plant.world_frame(),
            )
        return self._autodiff

    def _jacobian(self, plant, context, frame, world) -> np.ndarray:
        jacobian = plant.CalcJacobianTranslationalVelocity(
            context, JacobianWrtVariable.kV, frame, self._origin, world, world
        )
        return jacobian[: self._dimension]


def _gradients(entries: np.ndarray, n: int) -> np.ndarray:
    """The derivatives of an AutoDiffXd array's entries, one row per entry
    in row-major order, shape (entries.size, n). An entry that Drake left
    without derivatives (a constant, such as a Jacobian entry of a joint
    that does not move the point: a side branch of a tree) has a row of
    zeros; ExtractGradient reads those so, and gives no columns at all when
    every entry is such a constant."""
    gradients = ExtractGradient(entries.reshape(-1))
    if gradients.shape[1] == 0:
        return np.zeros((entries.size, n))
    # C order, as numpy builds from rows: products such as T^T mu then take
    # the same path through BLAS, to the last bit.
    return np.ascontiguousarray(gradients)


def _vector(value, size: int, name: str) -> np.ndarray:
    """value as a float array, or an object array if any entry is AutoDiffXd."""
    array = np.asarray(value)
    if array.shape != (size,):
        raise ValueError(f"{name} must have shape ({size},), got {array.shape}")
    if array.dtype == object:
        if not any(isinstance(entry, AutoDiffXd) for entry in array):
            array = array.astype(float)
        elif not all(isinstance(e, AutoDiffXd | numbers.Real) for e in array):
            raise ValueError(f"{name} must hold floats or AutoDiffXd scalars")
    elif array.dtype != float:
        array = array.astype(float)
    return array


def _finite_vector(value, size: int, name: str) -> np.ndarray:
    array = np.asarray(value, dtype=float)
    if array.shape != (size,):
        raise ValueError(f"{name} must have shape ({size},), got {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be finite, got {array.tolist()}")
    return array


def _show(array: np.ndarray) -> list:
    return np.round(array, 6).tolist()


class RobotPoints:
    """The points of a robot that must stay clear of the obstacles.

    Point 0 is the origin of the end-effector frame E; point j + 1 is the
    centre of collision sphere j (systems.navigation_function.
    CollisionSphere), a fixed offset in its frame. Each is given by the
    first d world coordinates of its position, and its Jacobian by the
    first d rows of the translational Jacobian with respect to v (= qdot
    for the joints navtrack supports). Points fixed in one frame are
    evaluated by one call each for positions and Jacobians.
    """

    def __init__(self, plant, end_effector_frame: str, spheres, dimension: int):
        """
        Args:
            plant: a finalized MultibodyPlant of any scalar type; the
                contexts passed later belong to it.
            end_effector_frame: the name of E.
            spheres: the collision spheres (frame, offset, radius, ...).
            dimension: d.

        Raises:
            ValueError: a sphere names a frame the plant does not have.
        """
        self._plant = plant
        self._world = plant.world_frame()
        self._dimension = int(dimension)
        self._count = 1 + len(spheres)
        groups: dict[str, list] = {end_effector_frame: [(0, np.zeros(3))]}
        for j, sphere in enumerate(spheres):
            if not plant.HasFrameNamed(sphere.frame):
                raise ValueError(
                    f"collision sphere {j}: the model has no frame named "
                    f"{sphere.frame!r}"
                )
            offset = np.asarray(sphere.offset, dtype=float).reshape(3)
            groups.setdefault(sphere.frame, []).append((j + 1, offset))
        self._groups = [
            (
                plant.GetFrameByName(name),
                np.array([offset for _, offset in members]).T.copy(),
                [index for index, _ in members],
            )
            for name, members in groups.items()
        ]
        # the points in group order -> in their own order
        grouped = [index for _, _, indices in self._groups for index in indices]
        self._order = np.argsort(np.array(grouped, dtype=np.int64))

    @property
    def count(self) -> int:
        """The number of points (the end effector and every sphere)."""
        return self._count

    def positions(self, context) -> np.ndarray:
        """The points' positions, shape (count, d), at the context's q."""
        d = self._dimension
        out = None
        for frame, offsets, indices in self._groups:
            p = self._plant.CalcPointsPositions(context, frame, offsets, self._world)
            if out is None:
                out = np.empty((self._count, d), dtype=p.dtype)
            out[indices] = p[:d].T
        return out

    def bias_accelerations(self, context) -> np.ndarray:
        """Every point's Jdot qdot, shape (count, d), at the context's (q, v):
        its acceleration at vdot = 0 (kV; v = qdot for the supported joints)."""
        d = self._dimension
        out = None
        for frame, offsets, indices in self._groups:
            bias = self._plant.CalcBiasTranslationalAcceleration(
                context,
                JacobianWrtVariable.kV,
                frame,
                offsets,
                self._world,
                self._world,
            )
            if out is None:
                out = np.empty((self._count, d), dtype=bias.dtype)
            out[indices] = bias[:d].T
        return out

    def positions_and_jacobians(self, context) -> tuple[np.ndarray, np.ndarray]:
        """(positions, shape (count, d); Jacobians, shape (count, d, nv))."""
        d, nv = self._dimension, self._plant.num_velocities()
        plant, world, context_ = self._plant, self._world, context
        positions, jacobians = [], []
        for frame, offsets, _ in self._groups:
            positions.append(plant.CalcPointsPositions(context_, frame, offsets, world))
            jacobians.append(
                plant.CalcJacobianTranslationalVelocity(
                    context_, JacobianWrtVariable.kV, frame, offsets, world, world
                )
            )
        # one concatenation and one reordering for all the frames
        points = np.concatenate(positions, axis=1)[:d].T[self._order]
        J = np.concatenate(jacobians).reshape(self._count, 3, nv)[self._order, :d]
        return points, J


def model_joint_limits(plant: MultibodyPlant) -> tuple:
    """The position limits of every one-coordinate joint that has both, as
    systems.navigation_function.JointLimit, in the order of q."""
    from systems.navigation_function import JointLimit

    limits = []
    for index in plant.GetJointIndices():
        joint = plant.get_joint(index)
        if joint.num_positions() != 1:
            continue
        lower = float(joint.position_lower_limits()[0])
        upper = float(joint.position_upper_limits()[0])
        if np.isfinite(lower) and np.isfinite(upper) and lower < upper:
            limits.append(
                JointLimit(joint.position_start(), joint.name(), lower, upper)
            )
    return tuple(sorted(limits, key=lambda limit: limit.index))
