"""The float fast paths agree with the general (AutoDiffXd-capable) paths.

CirclePath.evaluate and the controller take shorter routes for float inputs
(diagrams/benchmark.py measures why; the navigation function's compiled
kernel is held to the general code in tests/test_float_kernel.py). Each must
agree with the general route to 1e-12, and the controller's caching of
unchanged inputs must never return stale values.
"""

import dataclasses

import numpy as np
import pytest
from pydrake.autodiffutils import AutoDiffXd

from systems.navigation_function import (
    SphereWorld,
)
from systems.reference_path import CirclePath, TwoLinkKinematics
from tests.test_path_tracking_controller import STATES, evaluate, make_dut

WORLD = SphereWorld.make([0.5, 0.0], 0.5, [[0.5, 0.0], [0.9, -0.08]], [0.09, 0.025])
K, LAM = 10.0, 256.0


def value(x):
    """The float value of a float or AutoDiffXd scalar or array."""
    return np.vectorize(lambda y: y.value() if isinstance(y, AutoDiffXd) else y)(
        np.asarray(x, dtype=object)
    ).astype(float)


def assert_close(got, want, tolerance=1e-12):
    """|got - want| <= tolerance * max(1, |want|), entry by entry."""
    got, want = np.asarray(got, dtype=float), np.asarray(want, dtype=float)
    np.testing.assert_array_less(
        np.abs(got - want), tolerance * np.maximum(1.0, np.abs(want)) + 1e-300
    )


@pytest.mark.parametrize("direction", ["counterclockwise", "clockwise"])
@pytest.mark.parametrize("speed_law", ["task", "joint"])
@pytest.mark.parametrize("elbow", [1, -1])
def test_circle_path_float_path_matches_the_general_path(direction, speed_law, elbow):
    kin = TwoLinkKinematics(l1=0.5, l2=0.45, base=np.array([0.05, -0.02]), elbow=elbow)
    dut = CirclePath(
        center=[0.5, 0.1],
        radius=0.3,
        kinematics=kin,
        direction=direction,
        speed=0.5,
        speed_law=speed_law,
    )
    for r in np.linspace(-7.0, 7.0, 57):
        fast = dut.evaluate(r)  # numpy.float64: the float path
        general = dut.evaluate(AutoDiffXd(float(r)))
        for name in ("phi", "dphi", "ddphi", "v", "dv"):
            assert_close(getattr(fast, name), value(getattr(general, name)))


def test_circle_path_float_path_refuses_unreachable_points():
    kin = TwoLinkKinematics(l1=0.5, l2=0.5, base=np.zeros(2))
    dut = CirclePath(center=[0.9, 0.0], radius=0.3, kinematics=kin)
    with pytest.raises(ValueError, match="out of reach"):
        dut.evaluate(0.0)  # (1.2, 0)


@pytest.mark.parametrize("law", ["proposed", "naive", "quadratic"])
@pytest.mark.parametrize("t, q, v, g, r", STATES)
def test_controller_float_path_matches_autodiff(law, t, q, v, g, r):
    dut = make_dut(law=law, friction=(0.4, 0.1))
    context = evaluate(dut, t, q, v, g, r)
    dut_ad = dut.ToAutoDiffXd()
    context_ad = dut_ad.CreateDefaultContext()
    context_ad.SetTime(t)
    context_ad.SetContinuousState([AutoDiffXd(g), AutoDiffXd(r)])
    dut_ad.get_input_port().FixValue(
        context_ad, [AutoDiffXd(x) for x in np.concatenate([q, v])]
    )
    for name in ("generalized_force", "navigation_value", "reference_state"):
        assert_close(
            dut.GetOutputPort(name).Eval(context),
            value(dut_ad.GetOutputPort(name).Eval(context_ad)),
        )
    assert_close(
        dut.EvalTimeDerivatives(context).CopyToVector(),
        value(dut_ad.EvalTimeDerivatives(context_ad).CopyToVector()),
    )
    terms, terms_ad = dut.EvalControlTerms(context), dut_ad.EvalControlTerms(context_ad)
    assert_close(terms.rddot, value(terms_ad.rddot))


def fresh_terms(state):
    """ControlTerms at `state` from a new controller and context."""
    other = make_dut()
    return other.EvalControlTerms(evaluate(other, *state))


def test_unchanged_inputs_keep_the_cached_terms():
    dut = make_dut()
    t, q, v, g, r = STATES[1]
    context = evaluate(dut, t, q, v, g, r)
    first = dut.EvalControlTerms(context)
    # Writing the same values marks the cache out of date (as an integrator
    # step does); the terms are kept, not recomputed.
    context.SetContinuousState([g, r])
    dut.get_input_port().FixValue(context, np.concatenate([q, v]))
    assert dut.EvalControlTerms(context) is first
    # Any changed value is recomputed, and equals a fresh evaluation.
    for changed in [
        (t + 1e-9, q, v, g, r),
        (t, q + [0.0, 1e-9], v, g, r),
        (t, q, v + [1e-9, 0.0], g, r),
        (t, q, v, g - 1e-9, r),
        (t, q, v, g, r + 1e-9),
    ]:
        ct, cq, cv, cg, cr = changed
        context.SetTime(ct)
        context.SetContinuousState([cg, cr])
        dut.get_input_port().FixValue(context, np.concatenate([cq, cv]))
        got = dut.EvalControlTerms(context)
        want = fresh_terms(changed)
        assert got is not first
        np.testing.assert_array_equal(got.u, want.u)
        assert got.rddot == want.rddot and got.gdot == want.gdot


def test_interleaved_contexts_do_not_share_stale_values():
    # One controller, two contexts at different states: the controller's own
    # plant context (and the positions it last wrote) is shared by both.
    dut = make_dut()
    contexts = [evaluate(dut, *state) for state in STATES[:2]]
    wants = [fresh_terms(state).u for state in STATES[:2]]
    for _ in range(2):
        for context, want in zip(contexts, wants, strict=True):
            dut.get_input_port().FixValue(
                context, dut.get_input_port().Eval(context) + 0.0
            )
            np.testing.assert_array_equal(
                dut.GetOutputPort("generalized_force").Eval(context), want
            )
    clone = contexts[0].Clone()
    np.testing.assert_array_equal(
        dut.GetOutputPort("generalized_force").Eval(clone), wants[0]
    )


def _plant_path_dut():
    """make_dut's controller on the plant path (the compiled chain off)."""
    dut = make_dut()
    params = dataclasses.replace(dut.params, chain_model=False)
    plant, frame, path, world = dut._init_args[:4]
    return type(dut)(plant, frame, path, world, params)


def test_on_the_plant_path_time_derivatives_do_not_compute_the_force():
    # Behind a zero-order hold the force is read once per sample period, the
    # derivatives at every integrator stage: on the plant path (where M and
    # the bias terms are Python calls into the plant) they must not need M.
    dut = _plant_path_dut()
    assert not dut.uses_chain_model
    calls = []
    plant_force = dut._plant_force
    dut._plant_force = lambda *a: calls.append(1) or plant_force(*a)
    context = evaluate(dut, *STATES[1])
    dut.EvalTimeDerivatives(context)
    dut.GetOutputPort("navigation_value").Eval(context)
    assert calls == []
    u = dut.GetOutputPort("generalized_force").Eval(context)
    assert calls == [1]
    dut.GetOutputPort("generalized_force").Eval(context)
    assert calls == [1]
    # the same force as the chain's stage computes with the derivatives
    reference = make_dut()
    want = reference.GetOutputPort("generalized_force").Eval(
        evaluate(reference, *STATES[1])
    )
    assert_close(u, want)


def test_autodiff_time_derivatives_do_not_compute_the_force_terms():
    # AutoDiffXd keeps two cache entries: the rate terms, and the force's.
    dut = make_dut().ToAutoDiffXd()
    t, q, v, g, r = STATES[1]
    context = dut.CreateDefaultContext()
    context.SetTime(t)
    context.SetContinuousState([AutoDiffXd(g), AutoDiffXd(r)])
    dut.get_input_port().FixValue(
        context, [AutoDiffXd(x) for x in np.concatenate([q, v])]
    )
    dut.EvalTimeDerivatives(context)
    dut.GetOutputPort("navigation_value").Eval(context)
    assert not dut._rate_terms.is_out_of_date(context)
    assert dut._terms.is_out_of_date(context)
    dut.GetOutputPort("generalized_force").Eval(context)
    assert not dut._terms.is_out_of_date(context)
