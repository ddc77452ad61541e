"""Drive the servo prototype: Feetech protocol, bus, calibration, safety, emulator.

``GaitPlanner.run(HexapodDriver(...), LegOdometry(...).observer(driver, planner), x)`` walks
the planner on the servos: the targets paced in wall time within the driver's rate limit, the
body's pose from leg odometry (:class:`hexplan.model.LegOdometry`); :func:`walk` does it all
(rehearsed, stood up, walked, sat down: ``hexplan hw walk``, ``examples/hw_walk.py``).
"""

from hexplan.errors import (
    ServoError,
    ServoFaultError,
    ServoPortError,
    ServoProtocolError,
    ServoTimeoutError,
)
from hexplan.hw.bus import BAUD_RATE, ServoBus
from hexplan.hw.calibration import JOINT_KEYS, Calibration, JointCalibration, calibrate
from hexplan.hw.control_table import SERIES, Register, ServoSeries, series
from hexplan.hw.driver import DriverConfig, HexapodDriver
from hexplan.hw.emulator import EmulatedServo, Faults, ServoBusEmulator
from hexplan.hw.protocol import (
    BROADCAST_ID,
    BoardAngleCodec,
    ByteOrder,
    Instruction,
    Packet,
    PacketParser,
    StatusError,
)
from hexplan.hw.walking import HardwareWalk, walk

__all__ = [
    "BAUD_RATE",
    "BROADCAST_ID",
    "JOINT_KEYS",
    "SERIES",
    "BoardAngleCodec",
    "ByteOrder",
    "Calibration",
    "DriverConfig",
    "EmulatedServo",
    "Faults",
    "HardwareWalk",
    "HexapodDriver",
    "Instruction",
    "JointCalibration",
    "Packet",
    "PacketParser",
    "Register",
    "ServoBus",
    "ServoBusEmulator",
    "ServoError",
    "ServoFaultError",
    "ServoPortError",
    "ServoProtocolError",
    "ServoSeries",
    "ServoTimeoutError",
    "StatusError",
    "calibrate",
    "series",
    "walk",
]
