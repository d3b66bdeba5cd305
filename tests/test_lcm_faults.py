"""The LCM client's and the station's faults, each across processes in a
private network namespace (tests/lcm_namespace.py)."""

import json
import signal
import time

import numpy as np
import pytest

from diagrams.lcm_log import read_log
from diagrams.scenario import load_scenario
from tests.conftest import REPO
from tests.lcm_namespace import LCM_URL, finish, patient_scenario

PANDA = REPO / "models" / "panda.yaml"
Q0 = [-0.824, -0.06, -0.39, -2.215, 0.705, 1.643, 0.785]  # models/panda.yaml


def station(space, output, *extra):
    return space.popen(
        "diagrams.panda_station",
        "--scenario",
        str(PANDA),
        "--lcm-url",
        LCM_URL,
        "--no-meshcat",
        "--output",
        str(output),
        *extra,
    )


def client(space, output, *extra, scenario):
    return space.popen(
        "diagrams.lcm_controller",
        "--scenario",
        str(scenario),
        "--lcm-url",
        LCM_URL,
        "--output",
        str(output),
        *extra,
    )


def wait_until_cycling(output, process, size: int = 200_000) -> None:
    """Returns once the client's log (still being written) holds `size`
    bytes, i.e. it has been answering statuses for a while."""
    while True:
        logs = list(output.glob(".lcm.log.*"))
        if logs and logs[0].stat().st_size >= size:
            return
        if process.poll() is not None:
            raise AssertionError(f"the client ended early: {process.communicate()}")
        time.sleep(0.1)


def summary_of(output) -> dict:
    return json.loads((output / "summary.json").read_text())


def test_killed_station_stops_the_client_with_stale_status(lcm_namespace, tmp_path):
    patient = patient_scenario(tmp_path, status_timeout=2.0)
    scenario = load_scenario(patient, check_navigation_function=False)
    robot = station(lcm_namespace, tmp_path / "station", "--lockstep")
    dut = client(lcm_namespace, tmp_path, "--duration", "60", scenario=patient)
    wait_until_cycling(tmp_path, dut)
    robot.kill()
    code, _, err = finish(dut)
    assert code == 1, err  # a stop before the duration
    summary = summary_of(tmp_path)
    stopped = summary["stopped"]
    assert stopped["reason"] == "stale_status", stopped
    # it waited the watchdog's timeout, not less, for a status
    assert stopped["status_age"] >= scenario.hardware.status_timeout
    assert summary["cycles"] > 0
    # no command after the last status: the log's cycles are the summary's
    assert read_log(scenario, tmp_path / "lcm.log")["t"].size == summary["cycles"]


def test_a_command_stamped_with_the_simulation_clock_expires(lcm_namespace, tmp_path):
    # PandaCommandSender's own stamp, utime = the context's time (here
    # t = k ms from 0), with 20 N m on every joint: the station (real time)
    # must find every such command expired and brake instead.
    sender = lcm_namespace.python(
        f"""
import pathlib, time, numpy as np
from pydrake.lcm import DrakeLcm
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.lcm import LcmPublisherSystem
from pydrake.manipulation import PandaCommandSender, PandaControlMode
from drake import lcmt_panda_command
lcm = DrakeLcm({LCM_URL!r})
builder = DiagramBuilder()
sender = builder.AddSystem(PandaCommandSender(7, PandaControlMode.kTorque))
publisher = builder.AddSystem(LcmPublisherSystem.Make(
    "PANDA_COMMAND", lcmt_panda_command, lcm, use_cpp_serializer=True,
    publish_period=0.0))
builder.Connect(sender.get_output_port(), publisher.get_input_port())
diagram = builder.Build()
context = diagram.CreateDefaultContext()
sender.get_input_port().FixValue(sender.GetMyMutableContextFromRoot(context),
                                 np.full(7, 20.0))
done = pathlib.Path({str(tmp_path / "station.json")!r})
k = 0
while not done.exists():  # until the station has finished
    context.SetTime(k * 1e-3)
    publisher.ForcedPublish(publisher.GetMyContextFromRoot(context))
    time.sleep(1e-3)
    k += 1
"""
    )
    robot = station(lcm_namespace, tmp_path, "--duration", "2")
    code, _, err = finish(robot)
    assert code == 0, err
    finish(sender)
    counts = json.loads((tmp_path / "station.json").read_text())
    assert counts["commands"] > 0  # the commands arrived
    assert counts["applied"] == 0
    assert counts["expired"] > 0
    # braked at rest: gravity compensation and -kd v = 0 hold the arm where it
    # stood (20 N m applied for 1 ms would move it by ~1e-4 rad or more)
    np.testing.assert_allclose(counts["final_q"], Q0, rtol=0, atol=1e-9)


@pytest.mark.parametrize(
    "joints, named",
    [
        # panda_joint4's upper limit is -0.0698 rad
        ([-0.824, -0.06, -0.39, -0.05, 0.705, 1.643, 0.785], "'panda_joint4'"),
        # the shoulder tipped forward: the end effector beyond the wall
        ([-0.824, 0.74, -0.39, -2.215, 0.705, 1.643, 0.785], "the end effector"),
    ],
    ids=["beyond_a_joint_limit", "outside_F"],
)
def test_a_start_it_may_not_take_is_refused_and_nothing_published(
    lcm_namespace, tmp_path, joints, named
):
    robot = station(
        lcm_namespace,
        tmp_path / "station",
        "--lockstep",
        "--joints=" + ",".join(str(x) for x in joints),
    )
    dut = client(
        lcm_namespace,
        tmp_path / "client",
        "--duration",
        "1",
        scenario=patient_scenario(tmp_path),
    )
    code, out, err = finish(dut)
    assert code == 2, (out, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: the first status"), err
    assert named in lines[0] and "no command was published" in lines[0]
    robot.send_signal(signal.SIGINT)  # the station waits for a command still
    finish(robot)
    counts = json.loads((tmp_path / "station" / "station.json").read_text())
    assert counts["ended"] == "interrupted"
    assert counts["commands"] == 0 and counts["ticks"] == 0
    assert not list((tmp_path / "client").iterdir())  # nothing written


def test_a_torque_beyond_the_effort_limits_stops_and_is_named(lcm_namespace, tmp_path):
    # D1 = 2000 N m s/rad: at the start qbar_dot = -phi_dot, about 1 rad/s on
    # the shoulder, asks for ~2000 N m where the Panda's limit is 87 N m;
    # the ramp-in reaches it within a few ms.
    text = PANDA.read_text().replace(
        "D1: [15.0, 15.0, 8.0, 8.0, 3.0, 3.0, 3.0]",
        "D1: [2000.0, 2000.0, 2000.0, 2000.0, 2000.0, 2000.0, 2000.0]",
    )
    assert "2000.0" in text
    strong = patient_scenario(tmp_path, source=text)
    robot = station(lcm_namespace, tmp_path / "station", "--lockstep")
    dut = client(lcm_namespace, tmp_path, "--duration", "1", scenario=strong)
    code, _, err = finish(dut)
    assert code == 1, err
    stopped = summary_of(tmp_path)["stopped"]
    assert stopped["reason"] == "effort_limit", stopped
    assert "effort limit" in stopped["message"] and "joint" in stopped["message"]
    assert 0.0 < stopped["time"] < 0.1  # inside the 0.1 s ramp-in
    finish(robot)


def test_ctrl_c_stops_cleanly_with_the_log_and_summary_complete(
    lcm_namespace, tmp_path
):
    patient = patient_scenario(tmp_path)
    scenario = load_scenario(patient, check_navigation_function=False)
    robot = station(lcm_namespace, tmp_path / "station", "--lockstep")
    dut = client(lcm_namespace, tmp_path, "--duration", "20", scenario=patient)
    wait_until_cycling(tmp_path, dut)
    dut.send_signal(signal.SIGINT)
    code, _, err = finish(dut)
    assert code == 0, err
    summary = summary_of(tmp_path)
    assert summary["stopped"]["reason"] == "interrupted"
    assert 0 < summary["stopped"]["time"] < 20.0
    logged = read_log(scenario, tmp_path / "lcm.log")
    assert logged["t"].size == summary["cycles"] > 0
    assert summary["duration"] == pytest.approx(logged["t"][-1], abs=0)
    assert not list(tmp_path.glob(".lcm.log.*"))  # no temporary left
    finish(robot)


GARBAGE = {
    "wrong_type": ("message = lcmt_iiwa_status()", "is not lcmt_panda_status"),
    "wrong_joint_count": (
        "message = lcmt_panda_status()\n"
        "message.num_joints = 3\n"
        "for name in message.__slots__:  # every per-joint array\n"
        "    if isinstance(getattr(message, name), list):\n"
        "        setattr(message, name, [0.0] * 3)",
        "lcmt_panda_status.num_joints = 3, but the panda has 7 joints",
    ),
}


@pytest.mark.parametrize("kind", sorted(GARBAGE))
def test_garbage_on_the_status_channel_stops_cleanly(lcm_namespace, tmp_path, kind):
    message, sentence = GARBAGE[kind]
    # Garbage only, once the client is listening: it is published every
    # 10 ms until the client has stopped (its output folder has a summary).
    publisher = lcm_namespace.python(
        f"""
import time, pathlib
from pydrake.lcm import DrakeLcm
from drake import lcmt_iiwa_status, lcmt_panda_status
lcm = DrakeLcm({LCM_URL!r})
{message}
data = message.encode()
summary = pathlib.Path({str(tmp_path / "summary.json")!r})
while not summary.exists():
    lcm.Publish("PANDA_STATUS", data)
    time.sleep(0.01)
"""
    )
    dut = client(
        lcm_namespace, tmp_path, "--duration", "5", scenario=patient_scenario(tmp_path)
    )
    code, out, err = finish(dut)
    assert code == 1, err
    stopped = summary_of(tmp_path)["stopped"]
    assert stopped["reason"] == "bad_message"
    assert sentence in stopped["message"] and "\n" not in stopped["message"]
    assert summary_of(tmp_path)["cycles"] == 0  # nothing was answered
    finish(publisher)
