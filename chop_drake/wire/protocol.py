"""Drake's LCM robot protocol, per arm: the channels, the message types,
Drake's status/command translators and the driver's rate.

- The Panda (``robot: {name: panda}``): ``PANDA_STATUS`` /
  ``PANDA_COMMAND`` (``lcmt_panda_status`` / ``lcmt_panda_command``),
  torque control mode, 1 kHz (the Franka Control Interface's rate).
- An iiwa-type arm (a model file whose name contains ``iiwa``):
  ``IIWA_STATUS`` / ``IIWA_COMMAND`` (``lcmt_iiwa_status`` /
  ``lcmt_iiwa_command``) with joint torques, 200 Hz (Drake's
  ``kIiwaLcmStatusPeriod``, the FRI rate of Drake's iiwa driver).
- Every other arm (the Scorbot, planar2, the PUMA 560, a user's model):
  the iiwa messages with the arm's joint count, at the config's
  ``sample_period``.

The status is stamped with the driver's time (``utime``, µs); the command
echoes the utime of the status it answers, so the driver can tell a
command that is on time from a late one.
"""

import dataclasses
import struct

import numpy as np
from drake import (
    lcmt_iiwa_command,
    lcmt_iiwa_status,
    lcmt_panda_command,
    lcmt_panda_status,
)
from pydrake.manipulation import (
    IiwaCommandSender,
    IiwaControlMode,
    IiwaStatusReceiver,
    IiwaStatusSender,
    PandaCommandSender,
    PandaControlMode,
    PandaStatusReceiver,
    PandaStatusSender,
    kIiwaLcmStatusPeriod,
)

from chop_drake.configuration import ConfigError
from chop_drake.systems.arms.registry import arm_name
from chop_drake.wire.options import DEFAULT_URL

# An LcmPublisherSystem's own period and offset (s) here: beyond any run,
# so that it publishes only when the loop forces it (per-step publishing,
# its other mode, would also publish at the zero-length steps of
# Simulator.AdvanceTo).
NEVER = 1e9
# The Franka Control Interface's period (s).
PANDA_PERIOD = 0.001


@dataclasses.dataclass(frozen=True)
class ArmProtocol:
    """One arm's side of the protocol."""

    # "panda" | "iiwa".
    kind: str
    # The number of joints in the messages.
    n: int
    # The status channel (driver -> controller).
    status_channel: str
    # The command channel (controller -> driver).
    command_channel: str
    # The driver's status period (s).
    period: float

    @property
    def status_type(self):
        return lcmt_panda_status if self.kind == "panda" else lcmt_iiwa_status

    @property
    def command_type(self):
        return (lcmt_panda_command if self.kind == "panda"
                else lcmt_iiwa_command)

    def status_receiver(self):
        """Drake's status receiver and its (position, velocity) outputs."""
        if self.kind == "panda":
            r = PandaStatusReceiver(self.n)
            return r, r.GetOutputPort("position_measured"), \
                r.GetOutputPort("velocity_measured")
        r = IiwaStatusReceiver(self.n)
        return r, r.GetOutputPort("position_measured"), \
            r.GetOutputPort("velocity_estimated")

    def command_sender(self):
        """Drake's torque-command sender (its ``torque`` input)."""
        if self.kind == "panda":
            return PandaCommandSender(self.n, PandaControlMode.kTorque)
        return IiwaCommandSender(self.n, IiwaControlMode.kTorqueOnly)

    def status_sender(self):
        """Drake's status sender (a driver's side)."""
        if self.kind == "panda":
            return PandaStatusSender(self.n)
        return IiwaStatusSender(self.n)

    def as_dict(self, url):
        """metrics.json's ``protocol`` entry (on the bus ``url``)."""
        return {"kind": self.kind, "status_channel": self.status_channel,
                "command_channel": self.command_channel,
                "period_s": self.period, "url": url}

    def decode_command(self, data):
        """(utime, torques) of a command's bytes; raises ValueError for a
        message that is not this arm's command."""
        m = self.command_type.decode(data)
        if self.kind == "panda":
            if m.num_joint_torque != self.n:
                raise ValueError(f"{m.num_joint_torque} torques, expected "
                                 f"{self.n}")
        elif m.num_torques != self.n:
            raise ValueError(f"{m.num_torques} torques, expected {self.n}")
        return int(m.utime), list(m.joint_torque)

    def decode_state(self, data):
        """The [q; v] of a status's bytes, as the status receiver reads
        them (position measured; velocity estimated on the iiwa's
        message)."""
        m = self.status_type.decode(data)
        if self.kind == "panda":
            q, v = m.joint_position, m.joint_velocity
        else:
            q, v = m.joint_position_measured, m.joint_velocity_estimated
        if len(q) != self.n or len(v) != self.n:
            raise ValueError(f"{len(q)} positions and {len(v)} velocities, "
                             f"expected {self.n}")
        return np.array([*q, *v], dtype=float)


def message_utime(data):
    """The utime of an ``lcmt_iiwa_*`` or ``lcmt_panda_*`` message's
    bytes (its first field: a big-endian int64 after the 8-byte
    fingerprint)."""
    return struct.unpack_from(">q", data, 8)[0]


def protocol_for(config):
    """The ArmProtocol of ``config.robot`` (its rate checked against a
    zoh config's sample_period)."""
    robot = config.robot
    name = arm_name(robot)
    n = len(config.chi1)
    if not robot.urdf and robot.name == "panda":
        kind, period, prefix = "panda", PANDA_PERIOD, "PANDA"
    elif "iiwa" in name.lower():
        kind, period, prefix = "iiwa", float(kIiwaLcmStatusPeriod), "IIWA"
    else:
        kind, period, prefix = "iiwa", float(config.sample_period), "IIWA"
    if config.variant == "zoh" and abs(config.sample_period - period) > (
            1e-12 * period):
        raise ConfigError(
            f"robot {name!r}: its driver's status period is {period:g} s "
            f"({kind} protocol), but sample_period is "
            f"{config.sample_period:g} s; set sample_period: {period:g}")
    return ArmProtocol(kind=kind, n=n, status_channel=f"{prefix}_STATUS",
                       command_channel=f"{prefix}_COMMAND", period=period)


__all__ = ["ArmProtocol", "DEFAULT_URL", "NEVER", "PANDA_PERIOD",
           "message_utime", "protocol_for"]
