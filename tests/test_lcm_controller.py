"""The LCM client's pieces without LCM: the per-cycle mathematics, the
SampledController, the driver's message checks and the hardware keys."""

import drake
import numpy as np
import pytest
from pydrake.lcm import DrakeLcm

from diagrams.lcm_controller import make_lcm_controller, start_from
from diagrams.robot_drivers import PANDA, BadMessage, stamp_time
from diagrams.scenario import ScenarioError, load_scenario, validate_scenario
from systems.sampled_controller import command_torque, heun_step, ramp_scale
from tests.conftest import REPO

PANDA_SCENARIO = REPO / "models" / "panda.yaml"


def test_heun_step_is_the_trapezoidal_rule_on_a_linear_equation():
    # z' = a z: one step is z (1 + a h + (a h)^2 / 2), the Taylor polynomial
    # of exp(a h) to second order (the method's order).
    a, h = -3.0, 0.01
    z = np.array([2.0, -1.0])
    dut = heun_step(z, a * z, h, lambda zp: a * zp)
    np.testing.assert_allclose(
        dut, z * (1 + a * h + (a * h) ** 2 / 2), rtol=1e-15
    )  # one rounding per operation


def test_heun_step_error_is_second_order():
    # z' = cos(t) z from z(0) = 1: z(t) = exp(sin t). Halving h divides the
    # global error by 4 (ratio within [3.5, 4.5]: the O(h^3) remainder).
    def error(h):
        z, t = np.array([1.0]), 0.0
        for _ in range(round(1.0 / h)):
            z = heun_step(z, np.cos(t) * z, h, lambda zp, t=t: np.cos(t + h) * zp)
            t += h
        return abs(z[0] - np.exp(np.sin(1.0)))

    ratio = error(1e-2) / error(5e-3)
    assert 3.5 < ratio < 4.5, ratio


@pytest.mark.parametrize(
    "t, T, expected",
    [(0.0, 0.1, 0.0), (0.05, 0.1, 0.5), (0.1, 0.1, 1.0), (3.0, 0.1, 1.0)],
)
def test_ramp_scale(t, T, expected):
    assert ramp_scale(t, T) == pytest.approx(expected, abs=1e-15)


def test_no_ramp_in_is_the_full_torque_at_once():
    assert ramp_scale(0.0, 0.0) == 1.0


def test_command_torque_leaves_gravity_to_the_robot_unless_told():
    u = np.array([1.0, -2.0])
    tau_g = np.array([5.0, 7.0])  # the gravity force; u contains -tau_g
    without = command_torque(u, tau_g, 0.5, includes_gravity=False)
    with_gravity = command_torque(u, tau_g, 0.5, includes_gravity=True)
    np.testing.assert_allclose(without, 0.5 * (u + tau_g), rtol=0, atol=1e-15)
    # the robot applies -tau_g + command (without) or the command (with):
    # the same joint torque either way
    np.testing.assert_allclose(without - tau_g, with_gravity, rtol=0, atol=1e-15)
    full = command_torque(u, tau_g, 1.0, includes_gravity=True)
    np.testing.assert_allclose(full, u, rtol=0, atol=1e-15)


@pytest.mark.parametrize("utime", [0, 1000, 2999000, 1_766_640_000_123_456])
def test_stamp_time_gives_the_senders_utime_back(utime):
    # Drake's senders write int(time * 1e6), a truncation
    assert int(stamp_time(utime) * 1e6) == utime


def test_the_status_is_checked_before_it_is_read():
    good = drake.lcmt_panda_status()
    good.num_joints = 7
    for name in good.__slots__:
        if isinstance(getattr(good, name), list):
            setattr(good, name, [0.5] * 7)
    assert PANDA.decode_status(good.encode()).joint_position == tuple([0.5] * 7)
    with pytest.raises(BadMessage, match="is not lcmt_panda_status"):
        PANDA.decode_status(drake.lcmt_iiwa_status().encode())
    with pytest.raises(BadMessage, match="is not lcmt_panda_status"):
        PANDA.decode_status(b"\x00\x01garbage")


def test_hardware_keys_default_and_refuse_bad_values():
    scenario = load_scenario(PANDA_SCENARIO, check_navigation_function=False)
    hardware = scenario.hardware
    assert hardware.driver == "panda" and not hardware.command_includes_gravity
    assert hardware.ramp_in_time == 0.1 and hardware.status_timeout == 0.1
    scenario.hardware.ramp_in_time = -1.0
    with pytest.raises(ScenarioError, match=r"^hardware.ramp_in_time: must be >= 0"):
        validate_scenario(scenario, check_navigation_function=False)
    scenario.hardware.ramp_in_time = 0.1
    scenario.hardware.driver = "kuka"
    with pytest.raises(ScenarioError, match=r"^hardware.driver: must be one of panda"):
        validate_scenario(scenario, check_navigation_function=False)


def test_sampled_controller_steps_the_controller_diagram_by_heun():
    # Against an independent evaluation of the same controller diagram: z_1
    # by the trapezoidal rule, the torque at the predictor z~_1 (the one
    # evaluation before it), and the outputs at (z_1, x_1) after
    # complete_step; a second step that skips complete_step gives the same
    # numbers as one that calls it (the update then evaluates it first).
    scenario = load_scenario(PANDA_SCENARIO, check_navigation_function=False)
    _, handles = make_lcm_controller(scenario, DrakeLcm("memq://"))
    q0 = np.array(scenario.initial.joints)
    r0, z0 = start_from(scenario, handles, q0)
    dut = handles.sampled
    dut.set_initial_state(z0)
    diagram = handles.controller_diagram
    reference = diagram.CreateDefaultContext()

    def f(z, x, t):  # the controller's law depends on t too
        reference.SetTime(t)
        reference.SetContinuousState(z)
        diagram.get_input_port().FixValue(reference, x)
        return diagram.EvalTimeDerivatives(reference).CopyToVector()

    def force(z, x, t):
        f(z, x, t)
        return diagram.GetOutputPort("generalized_force").Eval(reference).copy()

    h = 1e-3
    x = [np.concatenate([q0 + k * 1e-3, np.full(7, 0.1 * k)]) for k in range(3)]
    f0 = f(z0, x[0], 0.0)
    z1_predictor = z0 + h * f0
    z1 = z0 + h / 2 * (f0 + f(z1_predictor, x[1], h))
    f1 = f(z1, x[1], h)
    z2 = z1 + h / 2 * (f1 + f(z1 + h * f1, x[2], 2 * h))

    def run(complete: bool):
        context = dut.CreateDefaultContext()
        outputs = []
        for k in range(3):
            dut.GetInputPort("estimated_state").FixValue(context, x[k])
            dut.GetInputPort("sample_time").FixValue(context, [k * h])
            dut.ExecuteForcedEvents(context, publish=False)
            outputs.append(
                (
                    dut.GetOutputPort("controller_state").Eval(context).copy(),
                    dut.GetOutputPort("generalized_force").Eval(context).copy(),
                )
            )
            if complete:
                dut.complete_step(context)
                if k == 1:  # the controller's context is at (z_1, x_1)
                    np.testing.assert_array_equal(
                        dut.controller_context.get_continuous_state_vector().CopyToVector(),
                        z1,
                    )
        return outputs

    completed, skipped = run(True), run(False)
    for (z_a, u_a), (z_b, u_b) in zip(completed, skipped, strict=True):
        np.testing.assert_array_equal(z_a, z_b)
        np.testing.assert_array_equal(u_a, u_b)
    # the same operations in the same order: one rounding per operation
    np.testing.assert_allclose(completed[1][0], z1, rtol=0, atol=1e-15)
    np.testing.assert_allclose(completed[2][0], z2, rtol=0, atol=1e-15)
    # the diagram's force at the same z and x, through another context: the
    # plant's and the compiled chain's rounding, 1e-12 N m
    for k, z in ((0, z0), (1, z1_predictor), (2, z1 + h * f1)):
        np.testing.assert_allclose(
            completed[k][1], force(z, x[k], k * h), rtol=0, atol=1e-12
        )
    assert not np.array_equal(z1_predictor, z1)  # the torque's state is z~
    assert z0[-1] == r0  # (g, r) come last, r(0) from initial.r0: nearest


def _evaluated_at_start(scenario):
    """The client's handles and its controller's context evaluated at the
    scenario's initial joints, at rest."""
    _, handles = make_lcm_controller(scenario, DrakeLcm("memq://"))
    controller = handles.controller
    q0 = np.array(scenario.initial.joints)
    context = controller.CreateDefaultContext()
    controller.get_input_port().FixValue(context, np.concatenate([q0, np.zeros(7)]))
    context.SetContinuousState([0.0, start_from(scenario, handles, q0)[0]])
    controller.EvalTimeDerivatives(context)
    return handles, context, q0


def test_the_controllers_stage_stands_in_for_the_monitor_only_where_it_can():
    # The client skips the free-space monitor where the controller's compiled
    # stage ran to the end at the measured q: it does so only where every
    # factor of Psi is positive. At the start (inside F) both agree; at a q
    # the stage did not see, on the plant path, and for the cbf_qp law (its
    # nominal quadratic stage has no factors) the monitor must tell.
    from diagrams.lcm_controller import MonitorContext

    scenario = load_scenario(PANDA_SCENARIO, check_navigation_function=False)
    handles, context, q0 = _evaluated_at_start(scenario)
    controller = handles.controller
    assert controller.uses_chain_model
    assert controller.all_factors_positive(context, q0)
    monitor = MonitorContext(handles.monitor)
    monitor.set_state(np.concatenate([q0, np.zeros(7)]))
    assert handles.monitor.check(monitor.context) is None
    assert not controller.all_factors_positive(context, q0 + 1e-9)
    plant, plant_context = handles.plant, handles.plant.CreateDefaultContext()
    plant.SetPositions(plant_context, q0)
    tau_g = plant.CalcGravityGeneralizedForces(plant_context)
    # the chain model's gravity is the plant's to rounding (about 1e-14 N m)
    np.testing.assert_allclose(controller.gravity_forces(q0), tau_g, rtol=0, atol=1e-12)
    for key, value, chain in (
        ("chain_model", False, False),
        ("law", "cbf_qp", True),
    ):
        variant = scenario.copy()
        if key == "law":
            variant.controller.law = value
        else:
            variant.implementation.chain_model = value
        handles, context, q0 = _evaluated_at_start(variant)
        assert handles.controller.uses_chain_model == chain
        assert not handles.controller.all_factors_positive(context, q0)
        np.testing.assert_allclose(
            handles.controller.gravity_forces(q0), tau_g, rtol=0, atol=1e-12
        )
