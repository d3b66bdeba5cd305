"""The scaling rule: hand-computed gains, invariance of U, similar simulations."""

import dataclasses
import json
import math
import subprocess
import sys

import numpy as np
import pytest

from diagrams.scaling_study import (
    PAPER_GAINS,
    gains_for,
    mapping_scales,
    rule_gains,
    scaled_model_scenario,
    scaled_scenario,
    scaled_urdf,
    similarity_check,
    starts_at_distances,
    with_gains,
)
from diagrams.scenario import load_scenario
from models import MODELS_DIR
from systems.navigation_function import (
    clearances,
    navigation_value_and_gradients,
)
from tests.conftest import PAPER_SCENARIO, REPO

MOBILE_BASE = MODELS_DIR / "mobile_base.yaml"


@pytest.fixture(scope="module")
def base():
    return load_scenario(MOBILE_BASE, check_navigation_function=False)


@pytest.fixture(scope="module")
def paper():
    return load_scenario(PAPER_SCENARIO, check_navigation_function=False)


def test_scaled_scenario_applies_the_rule(base):
    # L = 2, mu = 3, tau = 1.5 by hand: sigma = mu L^2 / tau^2 = 16 / 3,
    # mu / tau = 2; l = 4 obstacle functions, so lambda gains 2^(2 (8 - 4)).
    dut = scaled_scenario(base, length_scale=2.0, inertia_scale=3.0, time_scale=1.5)
    sigma, c0, c = 16.0 / 3.0, base.controller, dut.controller
    assert dut.workspace.boundary.center == [0.0, 0.0]
    assert dut.workspace.boundary.radius == 5.0
    assert [o.center for o in dut.workspace.obstacles] == [
        [0.0, 0.0],
        [3.2, 1.8],
        [-2.6, -2.4],
    ]
    assert [o.radius for o in dut.workspace.obstacles] == [0.9, 0.6, 0.6]
    np.testing.assert_allclose(dut.path.waypoints, 2.0 * np.array(base.path.waypoints))
    assert dut.path.speed == pytest.approx(base.path.speed * 2.0 / 1.5, rel=1e-15)
    assert dut.path.epsilon == pytest.approx(2.0 * base.path.epsilon, rel=1e-15)
    assert dut.initial.end_effector == [3.8, -2.4]
    assert dut.initial.joint_guess == [3.8, -2.4]
    assert dut.initial.r0 == base.initial.r0 == "nearest"
    # Each gain by its formula, to rounding.
    assert c.lambda_ == pytest.approx(c0.lambda_ * 256.0, rel=1e-15)
    assert c.k == pytest.approx(c0.k * sigma, rel=1e-15)
    np.testing.assert_allclose(c.D1, np.array(c0.D1) * 2.0, rtol=1e-15)
    np.testing.assert_allclose(c.D2, np.array(c0.D2) * 2.0, rtol=1e-15)
    assert c.gamma1 == pytest.approx(c0.gamma1 / 1.5, rel=1e-15)
    assert c.gamma2 == pytest.approx(c0.gamma2 * sigma**0.2, rel=1e-15)
    assert c.gamma4 == pytest.approx(c0.gamma4 * sigma, rel=1e-15)
    assert (c.kappa, c.gamma3, c.law) == (c0.kappa, c0.gamma3, c0.law)
    assert dut.simulation.duration == pytest.approx(1.5 * base.simulation.duration)
    assert dut.simulation.simulator_config.max_step_size == pytest.approx(
        1.5 * base.simulation.simulator_config.max_step_size
    )
    # The input is not changed.
    assert base.workspace.boundary.radius == 2.5


def test_gains_for_the_paper_gains_by_hand():
    # L = 2, mu = 10, tau = 1 on a model with damping 5: mu L^2 = 40.
    dut = gains_for(2.0, 10.0, damping=5.0, lambda_scale=3.0)
    assert dut.k == pytest.approx(400.0)
    assert dut.gamma4 == pytest.approx(200.0)
    assert dut.gamma2 == pytest.approx(10.0 * 40.0**0.2)
    assert dut.D1 == pytest.approx(10.0 * (0.75 + 60.0) - 5.0)
    assert dut.D2 == pytest.approx(300.0)
    assert dut.lambda_ == pytest.approx(768.0)
    assert (dut.kappa, dut.gamma1, dut.gamma3, dut.damping) == (8, 1.0, 0.8, 5.0)
    # D + D1 follows the rule whatever D is: a model damped more than
    # mu (D0 + D1_0) gets a negative D1.
    assert gains_for(1.0, 1.0, damping=100.0, lambda_scale=1.0).D1 == -39.25
    # The identity gives the reference back.
    same = gains_for(1.0, 1.0, damping=PAPER_GAINS.damping, lambda_scale=1.0)
    assert same == PAPER_GAINS


@pytest.mark.parametrize(
    "call, message",
    [
        (lambda b: scaled_scenario(b, length_scale=0.0, inertia_scale=1.0), "length"),
        (lambda b: scaled_scenario(b, length_scale=1.0, inertia_scale=-2), "inertia"),
        (
            lambda b: scaled_scenario(
                b, length_scale=1.0, inertia_scale=1.0, time_scale=math.nan
            ),
            "time_scale must be a finite number > 0, got nan",
        ),
        (lambda b: gains_for(2.0, 1.0, damping=0.0, lambda_scale=0.0), "lambda_scale"),
        (
            lambda b: gains_for(
                1.0,
                1.0,
                damping=1.0,
                lambda_scale=1.0,
                reference=dataclasses.replace(PAPER_GAINS, D2=61.0),
            ),
            "reference gains break D \\+ D1 > D2 > 0: D = 0.75, D1 = 60.0, D2 = 61.0",
        ),
    ],
)
def test_bad_scales_are_one_sentence(base, call, message):
    with pytest.raises(ValueError, match=message) as raised:
        call(base)
    assert "\n" not in str(raised.value)


def test_angles_are_refused(paper):
    with pytest.raises(ValueError, match="initial.elbow: a two-link arm's joint"):
        scaled_scenario(paper, length_scale=2.0, inertia_scale=1.0)
    text = (MODELS_DIR / "two_link_arm.urdf").read_text()
    with pytest.raises(ValueError, match="is revolute: only prismatic and fixed"):
        scaled_urdf(text, length_scale=2.0, inertia_scale=1.0)


def test_navigation_function_is_invariant_under_the_rule(base):
    # U(L q~) with the scaled world and lambda equals U0(q~) (U is homogeneous
    # of degree 0), so W = sigma W0 and dW/dq = (sigma / L) dW0/dq~. Only
    # rounding separates them: each O_i, s and the logs in U carry a relative
    # error of a few 1e-16, and kappa = 8 and l = 4 products and sums of them
    # stay below 1e-14 (measured 5e-15); 1e-12 leaves room.
    L, mu = 2.0, 3.0
    sigma = mu * L**2
    scaled = scaled_scenario(base, length_scale=L, inertia_scale=mu)
    worlds = [s.workspace.sphere_world() for s in (base, scaled)]
    gains = [
        {"kappa": s.controller.kappa, "lam": s.controller.lambda_, "k": s.controller.k}
        for s in (base, scaled)
    ]
    rng = np.random.default_rng(4)
    J = np.eye(2)  # f is the identity for the mobile base
    checked = 0
    while checked < 40:
        q, phi = rng.uniform(-2.5, 2.5, (2, 2))
        if (
            min(clearances(q, worlds[0])) <= 1e-3
            or min(clearances(phi, worlds[0])) <= 0
        ):
            continue
        W0, dq0, dphi0 = navigation_value_and_gradients(
            q - phi, q, J, worlds[0], **gains[0]
        )
        W, dq, dphi = navigation_value_and_gradients(
            L * (q - phi), L * q, J, worlds[1], **gains[1]
        )
        assert W / sigma == pytest.approx(W0, rel=1e-12)
        scale = np.abs(dq0).max() + np.abs(dphi0).max()
        np.testing.assert_allclose(dq * L / sigma, dq0, rtol=0, atol=1e-12 * scale)
        np.testing.assert_allclose(dphi * L / sigma, dphi0, rtol=0, atol=1e-12 * scale)
        checked += 1


def test_scaled_urdf_scales_the_mass_matrix_and_damping(tmp_path):
    from pydrake.multibody.plant import MultibodyPlant

    from models import load_arm
    from systems.path_tracking_controller import joint_damping

    text = (MODELS_DIR / "mobile_base.urdf").read_text()
    path = tmp_path / "scaled.urdf"
    path.write_text(
        scaled_urdf(text, length_scale=2.0, inertia_scale=3.0, time_scale=1.5)
    )
    plants = []
    for urdf in ("package://navtrack/mobile_base.urdf", str(path)):
        plant = MultibodyPlant(0.0)
        load_arm(plant, urdf)
        plant.Finalize()
        plants.append(plant)
    contexts = [p.CreateDefaultContext() for p in plants]
    for plant, context, q in zip(
        plants, contexts, ([0.3, -0.7], [0.6, -1.4]), strict=True
    ):
        plant.SetPositions(context, q)
    M0, M = (p.CalcMassMatrix(c) for p, c in zip(plants, contexts, strict=True))
    # The specification: M = diag(21, 20) kg, D = diag(5, 5) N s/m.
    np.testing.assert_allclose(M0, np.diag([21.0, 20.0]), rtol=1e-15)
    np.testing.assert_allclose(M, 3.0 * M0, rtol=1e-15)
    np.testing.assert_allclose(joint_damping(plants[1]), np.diag([10.0, 10.0]))
    # f(L q) = L f0(q): the frame `center` sits at (x, y, 0) in both.
    frames = [p.GetFrameByName("center") for p in plants]
    positions = [
        p.CalcPointsPositions(c, f, np.zeros(3), p.world_frame())[:, 0]
        for p, c, f in zip(plants, contexts, frames, strict=True)
    ]
    np.testing.assert_allclose(positions[1], 2.0 * positions[0], atol=1e-15)


@pytest.mark.parametrize("time_scale", [1.0, 1.5])
def test_fixed_step_runs_are_similar_to_rounding(base, time_scale):
    # With fixed steps (1 ms, and tau ms for the scaled copy) RK3 maps the
    # scaled state through the same arithmetic as the unscaled one, so the
    # rule must hold to rounding: about 1e-16 per operation over 1000 steps
    # (measured 8e-15 of the motion); 1e-11 leaves room.
    scenario = base.copy()
    scenario.simulation.simulator_config.use_error_control = False
    scenario.simulation.simulator_config.max_step_size = 1e-3
    dut = similarity_check(
        scenario,
        length_scale=2.0,
        inertia_scale=3.0,
        time_scale=time_scale,
        duration=1.0,
    )
    assert dut["motion_extent"] > 0.05  # the base moves [m]
    assert dut["relative_error_q"] < 1e-11
    assert dut["max_error_r"] < 1e-11
    assert dut["relative_error_g"] < 1e-11


def test_error_controlled_runs_are_similar_to_the_integrator_accuracy(base):
    # The scenario's own integrator: error-controlled RK3 at accuracy 1e-7,
    # which bounds each step's error in q (absolute, in the run's own metres)
    # and in g and v (relative above 1). The scaled run therefore takes other
    # steps, and the two runs differ by their integration errors: 1e-6 of the
    # motion is ten times that accuracy (measured: 3e-9 in q, 3e-8 in g).
    dut = similarity_check(base, length_scale=2.0, inertia_scale=3.0, duration=1.0)
    assert dut["steps"][0] != dut["steps"][1]  # not the same arithmetic
    assert dut["motion_extent"] > 0.05
    assert dut["relative_error_q"] < 1e-6
    assert dut["relative_error_g"] < 1e-6


def test_mapping_scales_of_a_scaled_copy_are_the_rule(base, tmp_path):
    # Carried over to a scaled copy of itself, the measured L and mu are the
    # copy's, and the path-matched lambda factor is the similar world's
    # L^(2 (kappa - l)): the F-area grid scales with the wall, so only
    # rounding of cell centres on a circle could differ.
    copy = scaled_model_scenario(base, tmp_path, length_scale=2.0, inertia_scale=3.0)
    dut = mapping_scales(base, copy, grid=30)
    assert dut["length_scale"] == pytest.approx(2.0, rel=1e-12)
    assert dut["inertia_scale"] == pytest.approx(3.0, rel=1e-12)
    assert dut["lambda_scale"] == pytest.approx(2.0 ** (2 * (8 - 4)), rel=1e-10)
    assert dut["measured"]["path_length_ratio"] == pytest.approx(2.0, rel=1e-9)


def test_mobile_base_yaml_is_tuned_by_the_rule(base, paper):
    # models/mobile_base.yaml gives the gains to 6 significant digits.
    dut = rule_gains(paper, base)["gains"]
    c = base.controller
    assert c.kappa == dut.kappa and c.gamma1 == dut.gamma1 and c.gamma3 == dut.gamma3
    for name in ("lambda_", "k", "gamma2", "gamma4"):
        assert getattr(c, name) == pytest.approx(getattr(dut, name), rel=1e-5), name
    np.testing.assert_allclose(c.D1, [dut.D1] * 2, rtol=1e-5)
    np.testing.assert_allclose(c.D2, [dut.D2] * 2, rtol=1e-5)
    # The configured base is the gains applied to it.
    assert with_gains(base, dut).controller.k == dut.k


def test_starts_lie_at_the_distances_and_clear_of_the_circles(base):
    distances = [0.25, 1.5, 3.5]
    dut = starts_at_distances(base, distances, r0=0.0, margin=0.1)
    target = np.array(base.path.waypoints[0])  # phi(0) is the first waypoint
    np.testing.assert_allclose(
        np.linalg.norm(np.array(dut) - target, axis=1), distances, rtol=1e-12
    )
    assert clearances(np.array(dut), base.workspace.sphere_world()).min() >= 0.1
    with pytest.raises(ValueError, match="no start at distance 6.0 m"):
        starts_at_distances(base, [6.0], r0=0.0)


def test_command_line_smoke(tmp_path):
    completed = subprocess.run(
        [
            sys.executable,
            "-m",
            "diagrams.scaling_study",
            "--starts",
            "2",
            "--max-distance",
            "1.0",
            "--duration",
            "0.3",
            "--similarity-duration",
            "0.2",
            "--workers",
            "1",
            "--grid",
            "20",
            "--output",
            str(tmp_path),
        ],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert completed.returncode == 0, completed.stderr
    result = json.loads((tmp_path / "scaling_study.json").read_text())
    assert len(result["starts"]) == 2
    for entry in result["starts"]:
        for name in ("paper", "rule"):
            assert entry[name]["collided"] is False
            assert entry[name]["duration"] == pytest.approx(0.3)
    for name in ("scaling_time_to_converge.png", "scaling_similarity.png"):
        assert (tmp_path / name).stat().st_size > 10_000
    assert "similarity" in completed.stdout


def test_command_line_rejects_bad_flags(tmp_path):
    completed = subprocess.run(
        [
            sys.executable,
            "-m",
            "diagrams.scaling_study",
            "--min-distance",
            "2",
            "--max-distance",
            "1",
            "--output",
            str(tmp_path / "out"),
        ],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert completed.returncode == 2
    assert (
        "--max-distance: must be >= --min-distance = 2.0, got 1.0" in completed.stderr
    )
    assert not (tmp_path / "out").exists()
