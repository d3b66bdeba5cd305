"""The lead-in (systems/lead_in_path.py, diagrams/lead_in.py): a C^2 path from
q(0) onto the scenario's path, clear of every obstacle, and runs along it."""

import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from pydrake.autodiffutils import AutoDiffXd

from diagrams import lead_in
from diagrams.run_scenario import ScenarioSimulation, reached_path_after, stall_report
from diagrams.scenario import ScenarioError, load_scenario, validate_scenario
from diagrams.validation import check_arm
from systems.lead_in_path import LeadInPath
from systems.navigation_function import clearances
from tests.conftest import load_continuous_paper_scenario
from tests.paper_model import forward_kinematics


@pytest.fixture(scope="module")
def paper():
    """The paper's scenario (continuous), its model and two lead-ins: one
    planned around O_1 (join at r = 60 degrees, the scenario's r(0)), one
    straight (join at r = 0, just ahead of the start)."""
    scenario = load_continuous_paper_scenario()
    scenario.path.lead_in = True
    model = check_arm(scenario)
    check = lead_in.FreeSpaceCheck(scenario, model.plant)
    planned = lead_in.make_lead_in(
        scenario, model.plant, model.path, model.q0, math.pi / 3, check=check
    )
    straight = lead_in.make_lead_in(
        scenario, model.plant, model.path, model.q0, 0.0, check=check
    )
    return SimpleNamespace(
        scenario=scenario, model=model, planned=planned, straight=straight
    )


def _path(paper, which):
    path = LeadInPath(paper.model.path)
    path.set_segment(getattr(paper, which).segment)
    return path


@pytest.mark.parametrize("which", ["planned", "straight"])
def test_the_lead_in_starts_at_q0_and_joins_the_path_c2(paper, which):
    dut = _path(paper, which)
    segment = getattr(paper, which).segment
    np.testing.assert_allclose(dut.phi(segment.r_start), paper.model.q0, atol=1e-12)
    # just before the join against the path at it: phi, phi', phi'', v, v'
    # agree to the rounding of the quintic's coefficients (1e-9 covers the
    # 1e-12 step in r times the derivatives' size)
    before = dut.evaluate(segment.r_join - 1e-12)
    at = paper.model.path.evaluate(segment.r_join)
    for a, b in zip(before, at, strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-9)
    assert dut.evaluate(segment.r_join + 0.1).phi == pytest.approx(
        paper.model.path.phi(segment.r_join + 0.1)
    )


@pytest.mark.parametrize("which", ["planned", "straight"])
def test_phi_prime_phi_second_and_v_prime_are_the_derivatives(paper, which):
    """Central differences with a step 1e-4 of the sample's knot interval w:
    on a quintic of that interval the truncation h^2 |d4 phi| / 6 is about
    1e-8 / 6 of |phi''| (d4 phi ~ |phi''| / w^2), rounding 1e-16 / h."""
    dut = _path(paper, which)
    segment = getattr(paper, which).segment
    knots = segment.knots
    rng = np.random.default_rng(3)
    for j in rng.integers(0, len(knots) - 1, 40):
        width = knots[j + 1] - knots[j]
        h = 1e-4 * width
        r = knots[j] + rng.uniform(0.1, 0.9) * width
        p, lo, hi = dut.evaluate(r), dut.evaluate(r - h), dut.evaluate(r + h)
        scale = 1.0 + np.abs(p.ddphi).max()
        np.testing.assert_allclose(
            p.dphi, (hi.phi - lo.phi) / (2 * h), atol=1e-6 * scale
        )
        np.testing.assert_allclose(
            p.ddphi, (hi.dphi - lo.dphi) / (2 * h), atol=1e-5 * scale
        )
        assert p.dv == pytest.approx(
            (hi.v - lo.v) / (2 * h), abs=1e-5 * (1 + abs(p.dv))
        )


@pytest.mark.parametrize("which", ["planned", "straight"])
def test_the_lead_in_is_c2_across_its_knots(paper, which):
    """Both sides of each interior knot: the left piece at the end of its
    interval, evaluated 1e-9 of it before the knot (phi''' times that step,
    at most about 1e-4 here, is the tolerance's scale), against the right
    piece at the knot."""
    dut = _path(paper, which)
    knots = getattr(paper, which).segment.knots
    for j in range(1, len(knots) - 1):
        step = 1e-9 * (knots[j] - knots[j - 1])
        lo, hi = dut.evaluate(knots[j] - step), dut.evaluate(knots[j])
        for a, b in zip(lo, hi, strict=True):
            np.testing.assert_allclose(a, b, rtol=1e-6, atol=1e-6)


def test_autodiff_evaluation_matches_float(paper):
    dut = _path(paper, "planned")
    segment = paper.planned.segment
    r = 0.5 * (segment.r_start + segment.r_join)
    p = dut.evaluate(AutoDiffXd(r, [1.0]))
    q = dut.evaluate(r)
    np.testing.assert_allclose([x.value() for x in p.phi], q.phi, rtol=1e-14)
    np.testing.assert_allclose([x.derivatives()[0] for x in p.phi], q.dphi, rtol=1e-12)
    assert p.v.value() == pytest.approx(q.v, rel=1e-14)
    # v' is a difference of terms of order 1 (s' / ||phi'|| and s phi' . phi''
    # / ||phi'||^3), evaluated in another order by AutoDiffXd: 1e-9 absolute
    assert p.v.derivatives()[0] == pytest.approx(q.dv, abs=1e-9)


@pytest.mark.parametrize("which", ["planned", "straight"])
def test_the_lead_in_stays_clear_by_an_independent_check(paper, which):
    """The end effector's clearance from the paper's closed-form kinematics
    (tests/paper_model.py) at points 1e-3 rad apart: positive, and no lower
    than the planner's least checked value by more than the end effector can
    move between its checked points (CHECK_STEP times ||J|| <= L1 + L2 = 1 m)."""
    found = getattr(paper, which)
    segment = found.segment
    world = paper.scenario.world()
    r = np.linspace(segment.r_start, segment.r_join, int(found.length / 1e-3))
    least = min(
        float(np.min(clearances(forward_kinematics(segment.evaluate(x).phi), world)))
        for x in r
    )
    assert least > 0.0
    assert least >= found.least_clearance - lead_in.CHECK_STEP * 1.0
    assert found.least_clearance >= 0.5 * min(
        paper.scenario.path.lead_in_clearance,
        float(np.min(clearances(forward_kinematics(paper.model.q0), world))) / 2,
    )


def test_a_clear_segment_is_straight_and_a_blocked_one_planned(paper):
    assert paper.straight.planner == "straight"
    # q(0), the approach point on the path's tangent, the join
    route = paper.straight.waypoints
    assert len(route) == 3
    np.testing.assert_array_equal(route[0], paper.model.q0)
    np.testing.assert_allclose(route[-1], paper.model.path.phi(0.0), atol=1e-15)
    assert paper.planned.planner in lead_in.PLANNERS
    # the straight route from q(0) to the 60-degree join crosses O_1
    join = paper.model.path.phi(math.pi / 3)
    world = paper.scenario.world()
    chord = [
        float(
            np.min(
                clearances(
                    forward_kinematics(paper.model.q0 + s * (join - paper.model.q0)),
                    world,
                )
            )
        )
        for s in np.linspace(0.0, 1.0, 200)
    ]
    assert min(chord) < 0.0


@pytest.mark.parametrize("which", ["planned", "straight"])
def test_the_rate_law_is_positive_and_meets_the_paths_joint_speed(paper, which):
    found = getattr(paper, which)
    segment = found.segment
    dut = _path(paper, which)
    r = np.linspace(segment.r_start, segment.r_join, 2000)
    points = [dut.evaluate(x) for x in r]
    assert min(p.v for p in points) > 0.0
    start = points[0]
    assert np.linalg.norm(start.dphi) * start.v == pytest.approx(
        lead_in.START_SPEED_FRACTION * found.speed, rel=1e-12
    )
    end = paper.model.path.evaluate(segment.r_join)
    assert points[-1].v == pytest.approx(end.v, rel=1e-9)


def test_the_same_start_gives_the_same_lead_in(paper):
    """Seeded from the problem: a fresh plan (no cache) is the same route."""
    lead_in._PLANS.clear()
    again = lead_in.make_lead_in(
        paper.scenario, paper.model.plant, paper.model.path, paper.model.q0, math.pi / 3
    )
    np.testing.assert_array_equal(again.waypoints, paper.planned.waypoints)


def _trajectory(t, error, r):
    return SimpleNamespace(
        t=np.asarray(t), tracking_error=np.asarray(error), r=np.asarray(r)
    )


def test_reached_path_after_is_past_the_lead_in_and_on_the_path_for_good():
    t = [0.0, 1.0, 2.0, 3.0, 4.0]
    small = [0.0, 0.0, 0.0, 0.0, 0.0]
    assert (
        reached_path_after(_trajectory(t, small, t), collided=False, r_join=2.5) == 3.0
    )
    assert (
        reached_path_after(_trajectory(t, small, t), collided=False, r_join=None) == 0.0
    )
    bumped = [0.0, 0.0, 0.0, 2e-3, 0.0]
    assert (
        reached_path_after(_trajectory(t, bumped, t), collided=False, r_join=0.5) == 4.0
    )
    assert (
        reached_path_after(_trajectory(t, small, t), collided=False, r_join=9.0) is None
    )
    assert (
        reached_path_after(_trajectory(t, small, t), collided=True, r_join=None) is None
    )


def test_the_stall_report_names_its_case():
    t = np.linspace(0.0, 3.0, 31)
    at_rest = SimpleNamespace(
        t=t,
        v=np.zeros((31, 2)),
        q=np.ones((31, 2)),
        tracking_error=np.full(31, 0.5),
    )
    moving = SimpleNamespace(**{**vars(at_rest), "v": np.full((31, 2), 0.1)})
    kwargs = {"k": 10.0, "gamma4": 5.0, "law": "proposed"}
    plateau = stall_report(
        at_rest, navigation_value=10.0 - 0.05, gradient_norm=0.02, **kwargs
    )
    assert plateau["case"] == "plateau"
    minimum = stall_report(at_rest, navigation_value=7.5, gradient_norm=1e-4, **kwargs)
    assert minimum["case"] == "spurious_minimum"
    other = stall_report(at_rest, navigation_value=3.0, gradient_norm=1.0, **kwargs)
    assert other["case"] == "other"
    assert (
        stall_report(moving, navigation_value=10.0, gradient_norm=0.0, **kwargs) is None
    )


def test_the_plateau_start_stalls_without_a_lead_in_and_tracks_with_one():
    """r(0) = 90 degrees: kU(0) close to k (the r(0) study), beyond gamma4, so
    r is frozen and the arm rests; with a lead-in the error stays below 1e-6 rad
    (the integrator's accuracy, 1e-4 default, acts on a state that starts on
    the path: measured 1e-9) and the path is reached."""
    scenario = load_continuous_paper_scenario()
    scenario.simulation.duration = 3.0
    stalled = ScenarioSimulation(scenario).run(r0=math.pi / 2).summary
    assert stalled["stall"]["case"] == "plateau"
    assert stalled["reached_path_after"] is None
    assert stalled["lead_in"] is None

    scenario.path.lead_in = True
    simulation = ScenarioSimulation(scenario)
    result = simulation.run(r0=math.pi / 2, duration=14.0)
    summary = result.summary
    assert not summary["collided"]
    assert summary["lead_in"]["r_join"] == pytest.approx(math.pi / 2)
    assert result.r0 == pytest.approx(summary["lead_in"]["r_start"])
    assert summary["reached_path_after"] is not None
    assert summary["reached_path_after"] >= summary["lead_in"]["duration"] * 0.5
    assert np.max(result.trajectory.tracking_error) < 1e-6
    assert summary["max_navigation_value"] < 1e-6  # g(0) = kU(0) = 0
    assert summary["stall"] is None


def test_lead_in_keys_are_checked(tmp_path):
    scenario = load_continuous_paper_scenario()
    for key, value in (
        ("lead_in_speed", -1.0),
        ("lead_in_acceleration", 0.0),
        ("lead_in_clearance", 0.0),
        ("lead_in_planning_time", float("inf")),
    ):
        bad = scenario.copy()
        setattr(bad.path, key, value)
        with pytest.raises(ScenarioError, match=f"path.{key}"):
            validate_scenario(bad, check_navigation_function=False)


def test_a_start_with_no_lead_in_is_refused_naming_the_key():
    """The 60-degree join needs the planner; a budget of 1 us finds nothing."""
    scenario = load_continuous_paper_scenario()
    scenario.path.lead_in = True
    scenario.path.lead_in_planning_time = 1e-6
    lead_in._PLANS.clear()
    with pytest.raises(ScenarioError, match="path.lead_in: from q\\(0\\): no clear"):
        validate_scenario(scenario, check_navigation_function=False)


def test_a_route_that_would_reverse_follows_the_path(paper):
    """At r = 270 degrees the path moves towards q(0): a route into the
    approach point would turn back on itself, so the ending meets the path
    earlier and follows it (its points lie on the path)."""
    join = lead_in._join(paper.model.path, paper.model.q0, 1.5 * math.pi, 8.0)
    ending = join.waypoints(paper.model.q0)
    assert len(ending) > 2
    for point in ending[1:]:
        r = lead_in.nearest_join(paper.model.path, point)
        assert np.linalg.norm(paper.model.path.phi(r) - point) < 1e-6
    # and the route's first leg runs along the path's tangent where it meets it
    start = paper.model.path.evaluate(lead_in.nearest_join(paper.model.path, ending[1]))
    leg = ending[0] - paper.model.q0
    assert leg @ start.dphi / np.linalg.norm(leg) / np.linalg.norm(start.dphi) >= (
        lead_in.REVERSAL_COSINE
    )


def test_a_start_at_a_spurious_minimum_reports_it():
    """paper_arm_shapes at its kappa 8: the spurious-minimum search
    (validation.find_spurious_minima) finds minima of kU other than the
    target; the arm started at the first one (kU = 7.54 there, below the
    plateau, r frozen since kU >= gamma4) rests there, at a gradient of
    order 1e-8 (measured)."""
    import warnings

    from diagrams.scenario import load_scenario
    from diagrams.validation import find_spurious_minima
    from tests.conftest import REPO

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        scenario = load_scenario(
            REPO / "models" / "paper_arm_shapes.yaml", check_navigation_function=False
        )
    scenario.implementation.filter_time_constant = 0.0
    scenario.implementation.sample_period = 0.0
    scenario.simulation.duration = 3.0
    model = check_arm(scenario)
    c = scenario.controller
    found = find_spurious_minima(
        scenario.world(),
        model.path,
        model.two_link,
        kappa=c.kappa,
        lam=c.lambda_,
        k=c.k,
    )
    r, x, W = found[0]
    assert W < c.k * (1 - 0.01)
    summary = ScenarioSimulation(scenario).run(end_effector=x, r0=float(r)).summary
    assert summary["stall"]["case"] == "spurious_minimum"
    assert summary["stall"]["navigation_value"] == pytest.approx(W, rel=1e-3)


def test_a_start_close_across_the_path_joins_elsewhere():
    """spatial_arm_links from x(0) = (0.598, -0.121, 0.403) (the 8th start of
    its 200-start Monte Carlo, seed 0): the nearest point of the path is
    0.1 rad away, too close to turn onto the path at its speed, so the
    lead-in joins elsewhere. Its joint acceleration
    phi'' v^2 + phi' v' v, taken here from central differences of phi and v
    in r (step 1e-5 of the lead-in: truncation ~1e-10 relative, rounding
    ~1e-16 / 1e-10), stays within the planner's bound."""
    scenario = load_scenario(
        Path(__file__).resolve().parent.parent / "models" / "spatial_arm_links.yaml"
    )
    scenario.path.lead_in = True
    scenario.initial.end_effector = [
        0.5981994315921104,
        -0.12078232030864644,
        0.40319692677381563,
    ]
    scenario.initial.r0 = "nearest"
    model = check_arm(scenario)
    check = lead_in.FreeSpaceCheck(scenario, model.plant)
    nearest = lead_in.nearest_join(model.path, model.q0)
    assert np.linalg.norm(model.path.phi(nearest) - model.q0) < 0.15
    with pytest.raises(lead_in.NoLeadIn, match="acceleration"):
        lead_in.make_lead_in(
            scenario, model.plant, model.path, model.q0, nearest, check=check
        )
    found = lead_in.make_lead_in(
        scenario, model.plant, model.path, model.q0, check=check
    )
    segment = found.segment
    # further along the path, within half a lap
    assert 0.0 < (segment.r_join - nearest) % model.path.period < math.pi
    bound = max(lead_in.LEAD_IN_ACCELERATION, lead_in.path_acceleration(model.path))
    h = 1e-5 * (segment.r_join - segment.r_start)
    largest = 0.0
    for r in np.linspace(segment.r_start + h, segment.r_join - h, 3000):
        lo, mid, hi = (segment.evaluate(float(x)) for x in (r - h, r, r + h))
        dphi = (hi.phi - lo.phi) / (2 * h)
        ddphi = (hi.phi - 2 * mid.phi + lo.phi) / h**2
        dv = (hi.v - lo.v) / (2 * h)
        largest = max(
            largest, float(np.linalg.norm(ddphi * mid.v**2 + dphi * dv * mid.v))
        )
    assert largest <= lead_in.ACCELERATION_SLACK * bound


def test_joins_ahead_are_further_along_at_their_spacing(paper):
    """Joint arc between consecutive candidates (polylines of 2000 points):
    AHEAD_SPACING, overshot by at most one of joins_ahead's steps (a tenth
    of the spacing)."""
    path, q0 = paper.model.path, paper.model.q0
    ahead = [lead_in.nearest_join(path, q0)] + lead_in.joins_ahead(path, q0)
    assert len(ahead) == lead_in.AHEAD_COUNT + 1
    assert np.all(np.diff(ahead) > 0)
    arcs = []
    for a, b in zip(ahead[:-1], ahead[1:], strict=True):
        phi = np.array([path.phi(float(x)) for x in np.linspace(a, b, 2000)])
        arcs.append(np.sum(np.linalg.norm(np.diff(phi, axis=0), axis=1)))
    ends = np.cumsum(arcs)
    for k, end in enumerate(ends, start=1):
        assert lead_in.AHEAD_SPACING * k - 1e-9 <= end
        assert end <= lead_in.AHEAD_SPACING * (k + 0.11)
