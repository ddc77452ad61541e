"""The hexplan exception tree: one base, bad-input errors that are ValueErrors, data-carrying leaves."""

from __future__ import annotations

__all__ = [
    "CalibrationError",
    "GeometryError",
    "HexplanError",
    "InvalidInputError",
    "JointLimitError",
    "NoSolutionFoundError",
    "NonFiniteError",
    "ServoError",
    "ServoFaultError",
    "ServoPortError",
    "ServoProtocolError",
    "ServoTimeoutError",
    "ShapeError",
    "SolverNotFoundError",
    "URDFError",
]


class HexplanError(Exception):
    """Base of every exception hexplan raises on purpose."""


class InvalidInputError(HexplanError, ValueError):
    """Bad input: the message names the argument or field and the expected form."""


class ShapeError(InvalidInputError):
    """An array argument has the wrong shape."""


class NonFiniteError(InvalidInputError):
    """An array argument holds NaN or infinity."""


class GeometryError(InvalidInputError):
    """A robot geometry is inconsistent (negative length, lower limit above upper, ...)."""


class URDFError(InvalidInputError):
    """A URDF cannot be read, or does not describe a hexapod with six 3-joint legs."""


class CalibrationError(InvalidInputError):
    """A servo calibration is missing joints, reuses ids, or maps limits outside the servo."""


class JointLimitError(InvalidInputError):
    """A joint value lies outside its limits, where the caller asked for a hard check."""

    def __init__(self, joint: str, value: float, lower: float, upper: float) -> None:
        self.joint = joint
        self.value = value
        self.lower = lower
        self.upper = upper
        super().__init__(
            f"joint {joint!r} = {value:.6g} rad is outside its limits [{lower:.6g}, {upper:.6g}] rad"
        )


class SolverNotFoundError(HexplanError, LookupError):
    """A back-end was asked for by name and is not available."""

    def __init__(self, kind: str, name: str, available: list[str]) -> None:
        self.kind = kind
        self.name = name
        self.available = available
        listed = ", ".join(repr(a) for a in sorted(available)) or "none"
        super().__init__(f"{kind} {name!r} is not available; available {kind}s: {listed}")


class NoSolutionFoundError(HexplanError):
    """A solver ran but returned no solution."""


class ServoError(HexplanError):
    """Base of the servo-bus errors."""


class ServoTimeoutError(ServoError, TimeoutError):
    """A servo did not answer within the timeout."""

    def __init__(self, servo_id: int, timeout_s: float) -> None:
        self.servo_id = servo_id
        self.timeout_s = timeout_s
        super().__init__(f"servo {servo_id} did not answer within {timeout_s * 1e3:.1f} ms")


class ServoPortError(ServoError):
    """The serial port cannot be opened, read or written."""


class ServoProtocolError(ServoError):
    """A malformed, truncated or corrupted packet, or a reply from the wrong servo."""


class ServoFaultError(ServoError):
    """A servo answered with error bits set in its status byte."""

    def __init__(self, servo_id: int, status: int, faults: tuple[str, ...]) -> None:
        self.servo_id = servo_id
        self.status = status
        self.faults = faults
        names = ", ".join(faults) or "unknown"
        super().__init__(f"servo {servo_id} reports fault 0x{status:02X}: {names}")
