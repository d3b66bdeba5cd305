"""What the LCM client and the simulated station know of a robot's driver.

One RobotDriver per driver, here and nowhere else: its channels and message
types, the Drake systems that read and write its messages, its status
message's layout (checked before anything reads it), and what the driver
does on the robot's side (the torque-rate limit, the command's expiry, the
brake of an expired command). The controller client
(diagrams/lcm_controller.py) and the station (diagrams/panda_station.py)
take everything driver-specific from it, so that another driver in torque
mode (the iiwa's ``IiwaCommandSender`` with ``IiwaControlMode.kTorqueOnly``,
``lcmt_iiwa_status``, whose measured velocity is ``velocity_estimated``) is
one more entry of DRIVERS.

The Panda's values are drake-franka-driver's (``franka_driver.cc``): in
torque mode it publishes ``lcmt_panda_status`` on PANDA_STATUS and takes
``lcmt_panda_command`` on PANDA_COMMAND; a command whose ``utime`` is more
than ``--expire_sec`` from the driver's wall clock is dropped, and without a
command the arm gets gravity compensation (added by the robot) and the
damping tau = -kd v with the driver's kd; the Franka Control Interface adds
gravity itself, so a command excludes it unless the driver is run with
``--remove_gravity_compensation``; libfranka limits the torque rate
(1000 N m/s for every joint of the Panda) and low-pass filters the command.
"""

from collections.abc import Callable
from dataclasses import dataclass

import drake
import numpy as np
from pydrake.lcm import DrakeLcm
from pydrake.manipulation import (
    PandaCommandReceiver,
    PandaCommandSender,
    PandaControlMode,
    PandaStatusReceiver,
    PandaStatusSender,
)
from pydrake.systems.lcm import LcmPublisherSystem, LcmSubscriberSystem


class BadMessage(ValueError):
    """A message that is not the driver's status (or command); one sentence."""


@dataclass(frozen=True)
class RobotDriver:
    """A robot driver's LCM interface in torque mode.

    Attributes:
        name: the key of DRIVERS (``hardware.driver``).
        num_joints: the joints the messages carry.
        status_channel, command_channel: the driver's default channels.
        status_type, command_type: the LCM message classes (drake.lcmt_*).
        make_status_receiver: () -> the system that reads a status message.
        make_command_sender: () -> the system that writes a torque command.
        make_status_sender, make_command_receiver: the station's side.
        position_port, velocity_port: the receiver's measured q and v ports.
        torque_port: the sender's and the command receiver's torque port.
        status_arrays: the status's per-joint arrays, each num_joints long.
        joint_count_field: the status field that gives the joint count.
        station_inputs: the status sender's inputs, by what they carry:
            "position", "velocity", "torque_commanded", "torque_measured".
        torque_rate_limit: [N m/s] the robot's limit on the commanded torque's
            rate, per joint.
        expire_time: [s] the driver's command expiry (its README's
            ``--expire_sec``).
        status_period: [s] the driver's status period.
        brake_damping: [N m s/rad] kd of the driver's brake tau = -kd v.
    """

    name: str
    num_joints: int
    status_channel: str
    command_channel: str
    status_type: type
    command_type: type
    make_status_receiver: Callable
    make_command_sender: Callable
    make_status_sender: Callable
    make_command_receiver: Callable
    position_port: str
    velocity_port: str
    torque_port: str
    status_arrays: tuple
    joint_count_field: str
    station_inputs: dict
    torque_rate_limit: np.ndarray
    expire_time: float
    brake_damping: np.ndarray
    status_period: float = 1e-3

    def decode_status(self, data: bytes):
        """The status message in `data`, its joint arrays checked.

        Raises:
            BadMessage: `data` is not a status message of this driver, or
                its joint count or an array's length is not num_joints.
        """
        try:
            message = self.status_type.decode(data)
        except Exception:
            raise BadMessage(
                f"a message of {len(data)} bytes on the status channel is not "
                f"{self.status_type.__name__} (its type fingerprint differs)"
            ) from None
        count = getattr(message, self.joint_count_field)
        if count != self.num_joints:
            raise BadMessage(
                f"{self.status_type.__name__}.{self.joint_count_field} = {count}, "
                f"but the {self.name} has {self.num_joints} joints"
            )
        for name in self.status_arrays:
            size = len(getattr(message, name))
            if size != self.num_joints:
                raise BadMessage(
                    f"{self.status_type.__name__}.{name} has {size} entries, but "
                    f"the {self.name} has {self.num_joints} joints"
                )
        return message

    def command_torque(self, message) -> np.ndarray:
        """The torque of a decoded command message."""
        return np.asarray(message.joint_torque, dtype=float)

    def brake_torque(self, v: np.ndarray) -> np.ndarray:
        """The driver's torque without a valid command, gravity aside: -kd v."""
        return -self.brake_damping * np.asarray(v, dtype=float)


PANDA = RobotDriver(
    name="panda",
    num_joints=7,
    status_channel="PANDA_STATUS",
    command_channel="PANDA_COMMAND",
    status_type=drake.lcmt_panda_status,
    command_type=drake.lcmt_panda_command,
    make_status_receiver=lambda: PandaStatusReceiver(7),
    make_command_sender=lambda: PandaCommandSender(7, PandaControlMode.kTorque),
    make_status_sender=lambda: PandaStatusSender(7),
    make_command_receiver=lambda: PandaCommandReceiver(7, PandaControlMode.kTorque),
    position_port="position_measured",
    velocity_port="velocity_measured",
    torque_port="torque",
    status_arrays=(
        "joint_position",
        "joint_velocity",
        "joint_torque",
    ),
    joint_count_field="num_joints",
    station_inputs={
        "position": "position_measured",
        "velocity": "velocity_measured",
        "torque_commanded": "torque_commanded",
        "torque_measured": "torque_measured",
    },
    torque_rate_limit=np.full(7, 1000.0),
    expire_time=0.05,
    # franka_driver.cc's joint damping gains (torque_kd_scale 1)
    brake_damping=np.array([37.5, 50.0, 37.5, 25.0, 5.0, 3.75, 2.5]),
)

DRIVERS = {"panda": PANDA}
"""The drivers by ``hardware.driver``."""


def stamp_time(utime: int) -> float:
    """A context time [s] from which Drake's senders write `utime` [us].

    The senders write ``utime = time * 1e6`` truncated to an integer, so the
    time is put half a microsecond past `utime` (which a double resolves up
    to 2^52 us, beyond any wall clock).
    """
    return (int(utime) + 0.5) / 1e6


def add_subscriber(builder, name: str, channel: str, message_type, lcm: DrakeLcm):
    """An LcmSubscriberSystem of a driver's message, as the C++ message
    that Drake's receivers take (use_cpp_serializer)."""
    return builder.AddNamedSystem(
        name,
        LcmSubscriberSystem.Make(channel, message_type, lcm, use_cpp_serializer=True),
    )


def add_publisher(builder, name: str, channel: str, message_type, lcm, source):
    """An LcmPublisherSystem of a driver's message from the output port
    `source` (a Drake sender's C++ message), published on ForcedPublish
    only."""
    publisher = builder.AddNamedSystem(
        name,
        LcmPublisherSystem.Make(
            channel, message_type, lcm, use_cpp_serializer=True, publish_period=0.0
        ),
    )
    builder.Connect(source, publisher.get_input_port())
    return publisher


def add_lcm_arguments(parser) -> None:
    """The flags the station and the client share: --scenario, --lcm-url."""
    parser.add_argument("--scenario", required=True, help="scenario YAML file")
    parser.add_argument(
        "--lcm-url",
        required=True,
        help="the LCM URL of the driver's network, e.g. "
        "'udpm://239.255.76.67:7667?ttl=0' (one host only)",
    )
