"""Control tables of the Feetech STS (e.g. STS3215) and SCS (e.g. SCS15) series."""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import MappingProxyType
from typing import Literal

from hexplan.errors import InvalidInputError
from hexplan.hw.protocol import ByteOrder

__all__ = ["SERIES", "Register", "ServoSeries", "series"]


@dataclass(frozen=True, slots=True)
class Register:
    """One control-table entry: address, size [bytes], and the direction bit of signed values."""

    address: int
    size: int
    sign_bit: int | None = None
    writable: bool = True
    eeprom: bool = False


@dataclass(frozen=True, slots=True)
class ServoSeries:
    """What differs between servo series.

    Attributes:
        name: ``"sts"`` or ``"scs"``.
        order: Byte order of 2-byte values.
        resolution: Position ticks per revolution-equivalent span (STS: 4096 per 360°).
        span: Mechanical range the ticks cover [rad].
        max_position: Largest position in ticks.
        model_number: Model number the emulator presents at address 3 (STS3215: 777; 0 where
            unknown).
        registers: Name → register.
    """

    name: str
    order: ByteOrder
    resolution: int
    span: float
    max_position: int
    model_number: int
    registers: MappingProxyType[str, Register]

    @property
    def ticks_per_radian(self) -> float:
        return self.resolution / self.span

    def register(self, name: str) -> Register:
        try:
            return self.registers[name]
        except KeyError:
            raise InvalidInputError(
                f"{self.name} servos have no register {name!r}; known: {sorted(self.registers)}"
            ) from None


_STS = {
    "model_number": Register(3, 2, writable=False, eeprom=True),
    "id": Register(5, 1, eeprom=True),
    "baud_rate": Register(6, 1, eeprom=True),
    "min_position_limit": Register(9, 2, eeprom=True),
    "max_position_limit": Register(11, 2, eeprom=True),
    "max_temperature_limit": Register(13, 1, eeprom=True),
    "position_offset": Register(31, 2, sign_bit=11, eeprom=True),
    "operating_mode": Register(33, 1, eeprom=True),
    "torque_enable": Register(40, 1),
    "acceleration": Register(41, 1),
    "goal_position": Register(42, 2, sign_bit=15),
    "goal_time": Register(44, 2),
    "goal_speed": Register(46, 2, sign_bit=15),
    "torque_limit": Register(48, 2),
    "lock": Register(55, 1),
    "present_position": Register(56, 2, sign_bit=15, writable=False),
    "present_speed": Register(58, 2, sign_bit=15, writable=False),
    "present_load": Register(60, 2, sign_bit=10, writable=False),
    "present_voltage": Register(62, 1, writable=False),  # [0.1 V]
    "present_temperature": Register(63, 1, writable=False),  # [°C]
    "status": Register(65, 1, writable=False),
    "moving": Register(66, 1, writable=False),
    "present_current": Register(69, 2, sign_bit=15, writable=False),
}

_SCS = {
    "model_number": Register(3, 2, writable=False, eeprom=True),
    "id": Register(5, 1, eeprom=True),
    "baud_rate": Register(6, 1, eeprom=True),
    "min_position_limit": Register(9, 2, eeprom=True),
    "max_position_limit": Register(11, 2, eeprom=True),
    "max_temperature_limit": Register(13, 1, eeprom=True),
    "torque_enable": Register(40, 1),
    "goal_position": Register(42, 2),
    "goal_time": Register(44, 2),
    "goal_speed": Register(46, 2),
    "lock": Register(48, 1),
    "present_position": Register(56, 2, writable=False),
    "present_speed": Register(58, 2, sign_bit=15, writable=False),
    "present_load": Register(60, 2, sign_bit=10, writable=False),
    "present_voltage": Register(62, 1, writable=False),
    "present_temperature": Register(63, 1, writable=False),
    "moving": Register(66, 1, writable=False),
}

SERIES: MappingProxyType[str, ServoSeries] = MappingProxyType(
    {
        # STS3215: 12-bit magnetic encoder, 4096 ticks per turn; model number 777
        "sts": ServoSeries(
            "sts", ByteOrder.LITTLE, 4096, 2 * math.pi, 4095, 777, MappingProxyType(_STS)
        ),
        # SCS15: 1024 ticks over 200°
        "scs": ServoSeries(
            "scs", ByteOrder.BIG, 1024, math.radians(200.0), 1023, 0, MappingProxyType(_SCS)
        ),
    }
)


def series(name: Literal["sts", "scs"] | str) -> ServoSeries:
    """The series called ``name``; InvalidInputError listing the known ones otherwise."""
    try:
        return SERIES[name.lower()]
    except (KeyError, AttributeError):
        raise InvalidInputError(f"unknown servo series {name!r}; known: {sorted(SERIES)}") from None
