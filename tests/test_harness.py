"""diagrams.harness: the JSON it writes and its refusal of bad input.

No assertion on speed: the wall times only have to be positive.
"""

import json

import pytest

from diagrams import harness


def test_a_short_run_writes_both_configurations(tmp_path, capsys):
    output = tmp_path / "out" / "harness.json"
    arguments = ["--duration", "0.2", "--repeats", "1", "--output", str(output)]
    assert harness.main(arguments) == 0
    dut = json.loads(output.read_text())
    assert dut["duration_s"] == 0.2
    assert dut["repeats"] == 1
    assert set(dut["configurations"]) == set(harness.CONFIGURATIONS)
    for entry in dut["configurations"].values():
        navtrack, twin = entry["navtrack_wall_time_s"], entry["twin_wall_time_s"]
        assert navtrack > 0.0
        assert twin > 0.0
        assert entry["ratio"] == pytest.approx(navtrack / twin, rel=1e-12)
        assert entry["twin_steps"] > 0
        assert entry["twin_integrator_steps"] > 0
        assert entry["navtrack_steps"] is None  # summary.json has no step count
        assert entry["navtrack_simulated_s"] == pytest.approx(0.2)
    experiment = dut["configurations"]["experiment"]
    continuous = dut["configurations"]["continuous"]
    assert experiment["sample_period_s"] > 0.0
    assert experiment["filter_time_constant_s"] > 0.0
    assert continuous["sample_period_s"] == 0.0
    assert continuous["filter_time_constant_s"] == 0.0
    printed = capsys.readouterr().out
    assert "experiment" in printed and "continuous" in printed
    assert list(tmp_path.joinpath("out").iterdir()) == [output]  # no temporary left


@pytest.mark.parametrize(
    "arguments, flag",
    [(["--repeats", "0"], "--repeats"), (["--duration", "-1"], "--duration")],
)
def test_bad_input_exits_2_with_one_sentence(arguments, flag, capsys):
    assert harness.main(arguments) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    message = captured.err.strip()
    assert message.startswith(f"error: {flag}: ")
    assert len(message.splitlines()) == 1
