"""The circle path in joint space, its derivatives and the speed laws."""

import numpy as np
import pytest

from systems.reference_path import CirclePath, TaskSpacePath, TwoLinkKinematics
from tests import paper_model

ARM = TwoLinkKinematics(l1=0.5, l2=0.5, base=np.zeros(2), elbow=1)


def make_dut(direction="counterclockwise", speed_law="task", elbow=1):
    kin = TwoLinkKinematics(l1=0.5, l2=0.5, base=np.zeros(2), elbow=elbow)
    return CirclePath(
        center=[0.5, 0.0],
        radius=0.3,
        kinematics=kin,
        direction=direction,
        speed=0.5,
        speed_law=speed_law,
    )


def test_initial_configuration_of_the_paper():
    # PAPER_NOTES: x(0) = (0.92, -0.21) gives q(0) = (-0.5617, 0.6745) rad.
    np.testing.assert_allclose(
        ARM.inverse(np.array([0.92, -0.21])), [-0.5617, 0.6745], atol=5e-5
    )


@pytest.mark.parametrize("direction", ["counterclockwise", "clockwise"])
@pytest.mark.parametrize("elbow", [1, -1])
def test_phi_traces_the_circle(direction, elbow):
    dut = make_dut(direction=direction, elbow=elbow)
    sense = 1.0 if direction == "counterclockwise" else -1.0
    for r in np.linspace(0.0, 2 * np.pi, 17):
        phi = dut.phi(r)
        expected = np.array([0.5 + 0.3 * np.cos(r), 0.3 * sense * np.sin(r)])
        np.testing.assert_allclose(
            paper_model.forward_kinematics(phi), expected, atol=1e-14
        )
        assert np.sign(phi[1]) == elbow


@pytest.mark.parametrize("direction", ["counterclockwise", "clockwise"])
@pytest.mark.parametrize("speed_law", ["task", "joint"])
def test_derivatives_match_finite_differences(direction, speed_law):
    # Central differences with h = 1e-5: truncation ~h^2 |phi'''| ~ 1e-9.
    dut = make_dut(direction=direction, speed_law=speed_law)
    h = 1e-5
    for r in np.linspace(0.1, 2 * np.pi, 11):
        point = dut.evaluate(r)
        plus, minus = dut.evaluate(r + h), dut.evaluate(r - h)
        np.testing.assert_allclose(
            point.dphi, (plus.phi - minus.phi) / (2 * h), atol=1e-8
        )
        np.testing.assert_allclose(
            point.ddphi, (plus.dphi - minus.dphi) / (2 * h), atol=1e-7
        )
        np.testing.assert_allclose(point.dv, (plus.v - minus.v) / (2 * h), atol=1e-7)


def test_phi_is_continuous_and_periodic():
    dut = make_dut()
    r = np.linspace(0.0, 2 * np.pi, 2001)
    phis = np.array([dut.phi(x) for x in r])
    assert np.max(np.abs(np.diff(phis, axis=0))) < 0.01
    np.testing.assert_allclose(phis[0], phis[-1], atol=1e-12)


def test_task_speed_law_gives_end_effector_speed():
    # speed_law task: ||J phi' v|| = v_d = 0.5 m/s, and v = v_d / R = 5/3 rad/s.
    dut = make_dut(speed_law="task")
    for r in np.linspace(0.0, 2 * np.pi, 9):
        point = dut.evaluate(r)
        np.testing.assert_allclose(point.v, 0.5 / 0.3, rtol=1e-14)
        xdot = paper_model.jacobian(point.phi) @ point.dphi * point.v
        np.testing.assert_allclose(np.linalg.norm(xdot), 0.5, rtol=1e-12)


def test_joint_speed_law_is_eq_11():
    # (11) as printed: v = v_d / ||dphi/dr||, i.e. ||qdot|| = v_d.
    dut = make_dut(speed_law="joint")
    for r in np.linspace(0.0, 2 * np.pi, 9):
        point = dut.evaluate(r)
        np.testing.assert_allclose(
            np.linalg.norm(point.dphi * point.v), 0.5, rtol=1e-12
        )


def test_unreachable_point_is_refused():
    with pytest.raises(ValueError, match="out of reach"):
        ARM.inverse(np.array([1.2, 0.0]))
    with pytest.raises(ValueError, match="singular"):
        ARM.inverse(np.array([1.0, 0.0]))


# Generic paths: Newton's inverse kinematics on the plant, splines, joint space.


@pytest.fixture(scope="module")
def arm_kinematics():
    from systems.kinematics import PlantKinematics
    from tests.conftest import make_arm_plant

    return PlantKinematics(make_arm_plant(), "end_effector", 2)


def generic_circle_path(kinematics, direction="counterclockwise", speed_law="task"):
    from systems.reference_path import TaskSpacePath
    from systems.task_curves import CircleCurve

    curve = CircleCurve(center=[0.5, 0.0], radius=0.3, direction=direction)
    return TaskSpacePath(
        curve=curve,
        kinematics=kinematics,
        guess=ARM.inverse(curve.evaluate(0.0)[0]),
        speed=0.5,
        speed_law=speed_law,
    )


@pytest.mark.parametrize("direction", ["counterclockwise", "clockwise"])
@pytest.mark.parametrize("speed_law", ["task", "joint"])
def test_generic_inverse_kinematics_agrees_with_the_closed_form(
    arm_kinematics, direction, speed_law
):
    # The same circle through Newton's method on the URDF plant and through
    # the closed form of Example 1. Newton stops at a task residual of 1e-12 m,
    # which is 1e-12 / sigma_min(J) < 1e-11 rad in q (sigma_min >= 0.09 on this
    # circle); phi' and phi'' inherit it through J^-1, so 1e-10 holds with margin.
    dut = generic_circle_path(arm_kinematics, direction, speed_law)
    closed = make_dut(direction, speed_law)
    for r in np.linspace(-7.0, 13.0, 57):
        got, want = dut.evaluate(float(r)), closed.evaluate(float(r))
        np.testing.assert_allclose(got.phi, want.phi, atol=1e-10)
        np.testing.assert_allclose(got.dphi, want.dphi, atol=1e-10)
        np.testing.assert_allclose(got.ddphi, want.ddphi, atol=1e-10)
        np.testing.assert_allclose([got.v, got.dv], [want.v, want.dv], atol=1e-10)
    np.testing.assert_array_equal(dut.winding, [0.0, 0.0])


def spline_path(kinematics, speed_law="task"):
    from systems.reference_path import TaskSpacePath
    from systems.task_curves import PeriodicSplineCurve

    points = [[0.82, 0.05], [0.68, 0.27], [0.38, 0.3], [0.2, 0.05], [0.32, -0.25]]
    curve = PeriodicSplineCurve(points)
    return TaskSpacePath(
        curve=curve,
        kinematics=kinematics,
        guess=ARM.inverse(curve.evaluate(0.0)[0]),
        speed=0.5,
        speed_law=speed_law,
    )


@pytest.mark.parametrize("speed_law", ["task", "joint"])
def test_spline_path_derivatives_match_finite_differences(arm_kinematics, speed_law):
    # Central differences with h = 1e-5: truncation h^2 |phi'''| / 6 ~ 1e-9 for
    # |phi'''| ~ 100 (a cubic spline's phi''' jumps at the breaks r_k = 2 pi k / 5,
    # which the points below avoid), rounding eps |phi| / h ~ 1e-10.
    dut = spline_path(arm_kinematics, speed_law)
    h = 1e-5
    for r in [0.3, 1.0, 2.0, 3.3, 4.4, 5.9, 7.0]:
        p, plus, minus = dut.evaluate(r), dut.evaluate(r + h), dut.evaluate(r - h)
        np.testing.assert_allclose(p.dphi, (plus.phi - minus.phi) / (2 * h), atol=1e-7)
        np.testing.assert_allclose(
            p.ddphi, (plus.dphi - minus.dphi) / (2 * h), atol=1e-7
        )
        assert p.dv == pytest.approx((plus.v - minus.v) / (2 * h), abs=1e-7)
        # f(phi(r)) is the spline up to the table's quintic interpolation
        # error (measured below 1e-12 m at 720 points; the contract is 1e-6).
        x = dut.curve.evaluate(r)[0]
        np.testing.assert_allclose(ARM.forward(p.phi), x, atol=1e-10)


def test_spline_path_autodiff_derivatives_equal_the_float_ones(arm_kinematics):
    # d(phi)/dr through AutoDiffXd must be phi' (and d(phi')/dr phi''): the
    # analysis diagram linearises through them. Both sides are exact up to
    # Newton's tolerance, 1e-11 rad (see above).
    from pydrake.autodiffutils import AutoDiffXd

    dut = spline_path(arm_kinematics)
    for r in [0.4, 2.5, 5.1]:
        got = dut.evaluate(AutoDiffXd(r, [1.0]))
        want = dut.evaluate(r)
        for ad, value, slope in (
            (got.phi, want.phi, want.dphi),
            (got.dphi, want.dphi, want.ddphi),
        ):
            np.testing.assert_allclose([a.value() for a in ad], value, atol=1e-11)
            np.testing.assert_allclose(
                [a.derivatives()[0] for a in ad], slope, atol=1e-9
            )
        assert got.v.derivatives()[0] == pytest.approx(want.dv, abs=1e-9)


@pytest.mark.parametrize(
    "name", ["spatial_arm.yaml", "mobile_base.yaml", "paper_arm_spline.yaml"]
)
def test_the_tabulated_branch_stays_within_1e6_m_of_the_task_curve(name):
    # The contract of a tabulated joint-space path: |f(phi(r)) - phi_x(r)| <=
    # 1e-6 m everywhere. Checked at 2000 random r over three laps, with f
    # from the plant (independent of the table), beside the midpoint
    # maximum the path measured itself.
    from diagrams import robot
    from diagrams.scenario import load_scenario
    from systems.reference_path import TaskSpacePath
    from tests.conftest import REPO

    scenario = load_scenario(REPO / "models" / name, check_navigation_function=False)
    plant = robot.load_plant(scenario.arm.urdf)
    kinematics = robot.plant_kinematics(scenario, plant)
    two_link = robot.two_link_kinematics(scenario, plant)
    dut = robot.reference_path(scenario, kinematics, two_link)
    assert isinstance(dut, TaskSpacePath)
    assert dut.max_task_deviation <= TaskSpacePath.TABLE_DEVIATION
    for r in np.random.default_rng(0).uniform(-2 * np.pi, 4 * np.pi, 2000):
        x = dut.curve.evaluate(float(r))[0]
        assert np.linalg.norm(kinematics.forward(dut.phi(float(r))) - x) <= 1e-6


def test_a_coarse_table_is_refined_until_the_deviation_holds(arm_kinematics):
    # 8 points per lap interpolate the circle's branch to about 1e-4 m; the
    # path doubles them until the midpoint deviation is below 1e-7 m.
    from systems.reference_path import TaskSpacePath
    from systems.task_curves import CircleCurve

    curve = CircleCurve(center=[0.5, 0.0], radius=0.3)
    dut = TaskSpacePath(
        curve=curve,
        kinematics=arm_kinematics,
        guess=ARM.inverse(curve.evaluate(0.0)[0]),
        speed=0.5,
        samples=8,
    )
    assert len(dut.table[0]) - 1 > 8
    assert dut.max_task_deviation <= TaskSpacePath.TABLE_DEVIATION


def test_the_tabulated_branch_is_c2_at_the_table_points(arm_kinematics):
    # Either side of a table point, 1e-9 apart in r, phi' and phi'' may
    # differ by no more than 2e-9 times the next derivative (below 100 on
    # this spline): 2e-7. Both sides also match the closed-form inverse
    # kinematics' derivatives by central differences (step 1e-4: truncation
    # 1e-8 times the fourth derivative, below 1e3, plus 1e-8 of rounding):
    # 2e-5.
    dut = spline_path(arm_kinematics)
    curve = dut.curve
    h = 1e-4

    def closed_form(r):
        return ARM.inverse(curve.evaluate(r)[0])

    r_table = dut.table[0]
    for r in r_table[1:-1:37]:
        r = float(r)
        left, right = dut.evaluate(r - 1e-9), dut.evaluate(r + 1e-9)
        np.testing.assert_allclose(left.ddphi, right.ddphi, atol=2e-7)
        np.testing.assert_allclose(left.dphi, right.dphi, atol=2e-7)
        np.testing.assert_allclose(left.phi, closed_form(r), atol=1e-6)
        dphi = (closed_form(r + h) - closed_form(r - h)) / (2 * h)
        ddphi = (closed_form(r + h) - 2 * closed_form(r) + closed_form(r - h)) / h**2
        for side in (left, right):
            np.testing.assert_allclose(side.dphi, dphi, atol=2e-5)
            np.testing.assert_allclose(side.ddphi, ddphi, atol=2e-5)


def test_a_path_around_the_base_winds_the_first_joint(arm_kinematics):
    # A circle of radius 0.6 about the base: theta_1 gains 2 pi per lap, and
    # phi is continued across laps (phi(r + 2 pi) = phi(r) + (2 pi, 0)).
    from systems.reference_path import TaskSpacePath
    from systems.task_curves import CircleCurve

    curve = CircleCurve(center=[0.0, 0.0], radius=0.6)
    dut = TaskSpacePath(
        curve=curve,
        kinematics=arm_kinematics,
        guess=ARM.inverse(curve.evaluate(0.0)[0]),
        speed=0.5,
    )
    np.testing.assert_allclose(dut.winding, [2 * np.pi, 0.0], atol=1e-12)
    for r in [0.3, 2.0, 5.5]:
        np.testing.assert_allclose(
            dut.phi(r + 2 * np.pi), dut.phi(r) + [2 * np.pi, 0.0], atol=1e-10
        )
        np.testing.assert_allclose(
            dut.phi(r - 4 * np.pi), dut.phi(r) - [4 * np.pi, 0.0], atol=1e-10
        )


def test_a_branch_through_a_singularity_is_refused(arm_kinematics):
    # A circle through the stretched arm (|x| = 1 m at r = pi / 2): the branch
    # cannot be continued there.
    from systems.kinematics import IKError
    from systems.reference_path import TaskSpacePath
    from systems.task_curves import CircleCurve

    curve = CircleCurve(center=[0.0, 0.55], radius=0.45)
    with pytest.raises(IKError, match=r"r = 1\.5\d+") as raised:
        TaskSpacePath(
            curve=curve,
            kinematics=arm_kinematics,
            guess=ARM.inverse(curve.evaluate(0.0)[0]),
            speed=0.5,
        )
    assert "path" in str(raised.value)


def test_joint_space_path_is_the_spline_itself(arm_kinematics):
    # phi(r) = the joint spline; the task speed law uses phi_x' = J phi' and
    # phi_x'' = J phi'' + Jdot phi', compared here with central differences
    # of f(phi(r)) (h = 1e-5, truncation ~1e-9).
    from systems.reference_path import JointSpacePath
    from systems.task_curves import PeriodicSplineCurve

    curve = PeriodicSplineCurve([[-0.5, 1.2], [0.2, 1.0], [0.6, 1.4], [0.1, 1.7]])
    dut = JointSpacePath(curve=curve, speed=0.4, kinematics=arm_kinematics)
    h = 1e-5
    for r in [0.5, 2.0, 4.0, 6.0]:
        point = dut.evaluate(r)
        np.testing.assert_array_equal(point.phi, curve.evaluate(r)[0])
        x = [ARM.forward(dut.phi(r + s)) for s in (-h, 0.0, h)]
        dx = (x[2] - x[0]) / (2 * h)
        ddx = (x[2] - 2 * x[1] + x[0]) / h**2
        assert point.v == pytest.approx(0.4 / np.linalg.norm(dx), rel=1e-8)
        dv = -0.4 * dx.dot(ddx) / np.linalg.norm(dx) ** 3
        assert point.dv == pytest.approx(dv, rel=1e-4, abs=1e-6)


class SquaringKinematics:
    """f(q) = (q0^2 - q1^2, 2 q0 q1), complex squaring: a local
    diffeomorphism away from 0 whose lift of a loop around 0 does not close
    (it ends at -phi(0)). Coordinates are lengths, not angles."""

    num_positions = 2
    angular = np.array([False, False])

    def forward(self, q):
        return np.array([q[0] ** 2 - q[1] ** 2, 2 * q[0] * q[1]])

    def jacobian(self, q):
        return 2 * np.array([[q[0], -q[1]], [q[1], q[0]]])

    def inverse(self, x, guess):
        q = np.asarray(guess, dtype=float)
        for _ in range(50):
            q = q - np.linalg.solve(self.jacobian(q), self.forward(q) - x)
        return q


def test_a_branch_that_does_not_close_is_refused():
    from systems.kinematics import IKError
    from systems.reference_path import TaskSpacePath
    from systems.task_curves import CircleCurve

    with pytest.raises(IKError, match="branch does not close") as raised:
        TaskSpacePath(
            curve=CircleCurve(center=[0.0, 0.0], radius=1.0),
            kinematics=SquaringKinematics(),
            guess=np.array([1.0, 0.0]),
            speed=0.5,
            speed_law="joint",
        )
    # The lift of the unit circle from (1, 0) ends at (-1, 0).
    assert "[-2.0, 0.0]" in str(raised.value)


def test_any_drake_trajectory_is_a_path(arm_kinematics):
    # The waypoint spline as a user's own PiecewisePolynomial (task space,
    # periodic) gives the same joint-space path as path.waypoints; an open
    # BezierCurve in joint space is followed as given.
    from pydrake.trajectories import BezierCurve, PiecewisePolynomial

    from systems.reference_path import JointSpacePath, TaskSpacePath
    from systems.task_curves import PeriodicSplineCurve, TrajectoryCurve

    points = np.array([[0.82, 0.05], [0.68, 0.27], [0.38, 0.3], [0.2, 0.05]])
    samples = np.vstack([points, points[:1]]).T
    breaks = 2 * np.pi * np.arange(5) / 4
    user = PiecewisePolynomial.CubicWithContinuousSecondDerivatives(
        breaks, samples, periodic_end_condition=True
    )
    guess = ARM.inverse(points[0])
    options = dict(kinematics=arm_kinematics, guess=guess, speed=0.5)
    dut = TaskSpacePath(curve=TrajectoryCurve(user, periodic=True), **options)
    reference = TaskSpacePath(curve=PeriodicSplineCurve(points), **options)
    for r in [0.1, 1.7, 4.0, 8.5]:
        got, want = dut.evaluate(r), reference.evaluate(r)
        np.testing.assert_allclose(got.phi, want.phi, atol=1e-12)
        np.testing.assert_allclose(got.ddphi, want.ddphi, atol=1e-9)
        assert got.dv == pytest.approx(want.dv, abs=1e-9)
    control = np.array([[-0.5, 0.0, 0.4], [1.2, 1.5, 1.1]])
    bezier = BezierCurve(0.0, 3.0, control)
    joint = JointSpacePath(
        curve=TrajectoryCurve(bezier, periodic=False),
        speed=0.3,
        kinematics=arm_kinematics,
    )
    assert joint.period is None
    for r in [0.0, 1.2, 3.0]:
        np.testing.assert_allclose(joint.phi(r), bezier.value(r).ravel(), atol=1e-15)


@pytest.mark.parametrize("speed_law", ["task", "joint"])
def test_an_open_task_path_refuses_r_outside_its_domain(arm_kinematics, speed_law):
    # An open (non-periodic) curve has no phi beyond its ends: the table must
    # not extrapolate its last quintic there, with either speed law.
    from pydrake.trajectories import PiecewisePolynomial

    from systems.task_curves import TrajectoryCurve

    points = np.array([[0.82, 0.05], [0.68, 0.27], [0.38, 0.3]]).T
    curve = PiecewisePolynomial.CubicShapePreserving([0.0, 1.0, 2.0], points)
    dut = TaskSpacePath(
        curve=TrajectoryCurve(curve, periodic=False),
        kinematics=arm_kinematics,
        guess=ARM.inverse(points[:, 0]),
        speed=0.3,
        speed_law=speed_law,
    )
    assert dut.period is None
    np.testing.assert_allclose(
        arm_kinematics.forward(dut.evaluate(2.0).phi), points[:, 2], atol=1e-6
    )
    for r in (-0.01, 2.0 + 1e-6, 2.5):
        with pytest.raises(ValueError, match="outside the path's domain"):
            dut.evaluate(r)
    # A domain whose end start + h * samples does not reproduce in floating
    # point (the table's last point was 1 ulp short of 3.94): both ends work.
    shifted = PiecewisePolynomial.CubicShapePreserving([2.0, 2.97, 3.94], points)
    dut = TaskSpacePath(
        curve=TrajectoryCurve(shifted, periodic=False),
        kinematics=arm_kinematics,
        guess=ARM.inverse(points[:, 0]),
        speed=0.3,
        speed_law=speed_law,
    )
    for r, point in ((2.0, points[:, 0]), (3.94, points[:, 2])):
        np.testing.assert_allclose(
            arm_kinematics.forward(dut.evaluate(r).phi), point, atol=1e-6
        )


def _assert_table_point_is_evaluate(dut, rs):
    """table_point (the stage's compiled evaluation) against evaluate: phi,
    phi' and phi'' take the same operations (the same compiled quintic), so
    they are equal; v and v' sum the speed terms' dot products in a loop
    where evaluate calls numpy's dot, so they may differ in the last bits
    (4 ulp of their size)."""
    from systems.reference_path import table_point

    constants = dut.table_constants()
    assert constants is not None
    for r in rs:
        ok, phi, dphi, ddphi, v, dv = table_point(float(r), constants)
        want = dut.evaluate(float(r))
        assert ok
        np.testing.assert_array_equal(phi, want.phi)
        np.testing.assert_array_equal(dphi, want.dphi)
        np.testing.assert_array_equal(ddphi, want.ddphi)
        assert abs(v - want.v) <= 4 * np.spacing(abs(want.v))
        assert abs(dv - want.dv) <= 4 * np.spacing(max(abs(want.dv), abs(v)))


@pytest.mark.parametrize("name", ["spatial_arm.yaml", "panda.yaml"])
def test_the_compiled_table_point_is_evaluate(name):
    # Three laps either side, and the table's own points (the interval
    # boundaries, where j rounds).
    from diagrams import robot
    from diagrams.scenario import load_scenario
    from tests.conftest import REPO

    scenario = load_scenario(REPO / "models" / name, check_navigation_function=False)
    plant = robot.load_plant(scenario.arm.urdf)
    kinematics = robot.plant_kinematics(scenario, plant)
    dut = robot.reference_path(scenario, kinematics, None)
    nodes = dut.table[0]
    rs = np.concatenate(
        [
            np.random.default_rng(1).uniform(-6 * np.pi, 6 * np.pi, 300),
            nodes[::37],
            nodes[::53] + 2 * np.pi,
        ]
    )
    _assert_table_point_is_evaluate(dut, rs)


@pytest.mark.parametrize("speed_law", ["task", "joint"])
def test_the_compiled_table_point_of_a_circle_path(arm_kinematics, speed_law):
    dut = generic_circle_path(arm_kinematics, "clockwise", speed_law)
    rs = np.random.default_rng(2).uniform(-4 * np.pi, 4 * np.pi, 200)
    _assert_table_point_is_evaluate(dut, rs)


def test_the_compiled_table_point_declines_outside_an_open_domain(arm_kinematics):
    # The joint speed law on an open spline: compiled (the task law would need
    # the spline's Drake trajectory, so evaluate serves it: no constants).
    from pydrake.trajectories import PiecewisePolynomial

    from systems.reference_path import table_point
    from systems.task_curves import TrajectoryCurve

    points = np.array([[0.82, 0.05], [0.68, 0.27], [0.38, 0.3]]).T
    curve = PiecewisePolynomial.CubicShapePreserving([0.0, 1.0, 2.0], points)
    paths = {
        law: TaskSpacePath(
            curve=TrajectoryCurve(curve, periodic=False),
            kinematics=arm_kinematics,
            guess=ARM.inverse(points[:, 0]),
            speed=0.3,
            speed_law=law,
        )
        for law in ("task", "joint")
    }
    assert paths["task"].table_constants() is None
    dut = paths["joint"]
    _assert_table_point_is_evaluate(dut, np.linspace(0.0, 2.0, 41))
    for r in (-0.01, 2.0 + 1e-6, 2.5):
        assert not table_point(r, dut.table_constants())[0]
