"""The exception tree: bad input is a ValueError, timeouts are TimeoutErrors, messages are right."""

from __future__ import annotations

import pytest

from hexplan import errors


def test_bad_input_errors_are_value_errors() -> None:
    for cls in (errors.ShapeError, errors.NonFiniteError, errors.GeometryError, errors.URDFError):
        assert issubclass(cls, errors.InvalidInputError)
        assert issubclass(cls, ValueError)
        assert issubclass(cls, errors.HexplanError)


def test_joint_limit_error_message_and_data() -> None:
    e = errors.JointLimitError("front_right_femur", 1.75, -1.5, 1.5)
    assert (e.joint, e.value, e.lower, e.upper) == ("front_right_femur", 1.75, -1.5, 1.5)
    assert str(e) == "joint 'front_right_femur' = 1.75 rad is outside its limits [-1.5, 1.5] rad"


def test_servo_timeout_is_a_timeout_error() -> None:
    e = errors.ServoTimeoutError(7, 0.02)
    assert isinstance(e, TimeoutError) and isinstance(e, errors.ServoError)
    assert str(e) == "servo 7 did not answer within 20.0 ms"
    with pytest.raises(TimeoutError):
        raise e


def test_servo_fault_lists_decoded_bits() -> None:
    e = errors.ServoFaultError(3, 0x24, ("overheat", "overload"))
    assert str(e) == "servo 3 reports fault 0x24: overheat, overload"


def test_solver_not_found_lists_what_is_available() -> None:
    e = errors.SolverNotFoundError("posture solver", "gurobi", ["osqp", "ipopt"])
    assert isinstance(e, LookupError)
    assert (
        str(e)
        == "posture solver 'gurobi' is not available; available posture solvers: 'ipopt', 'osqp'"
    )
