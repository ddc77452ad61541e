"""The JointBackend protocol and the dependency-free MockBackend."""

from __future__ import annotations

import numpy as np
import pytest

from hexplan.errors import NonFiniteError, ShapeError
from hexplan.model import Hexapod
from hexplan.model.backend import JointBackend, JointState, MockBackend


def test_mock_backend_tracks_commands_within_limits(robot: Hexapod) -> None:
    mock = MockBackend(robot.lower, robot.upper, q0=robot.neutral_configuration())
    assert isinstance(mock, JointBackend)
    state = mock.read()
    assert isinstance(state, JointState)
    np.testing.assert_allclose(state.q, robot.neutral_configuration())
    mock.send(np.full((6, 3), 10.0))  # far beyond every upper limit
    np.testing.assert_array_equal(mock.read().q, robot.upper)
    assert len(mock.commands) == 1 and mock.read().timestamp >= state.timestamp
    with pytest.raises(ShapeError, match=r"q must have shape \(6, 3\)"):
        mock.send(np.zeros(18))
    with pytest.raises(NonFiniteError, match="q must be finite"):
        mock.send(np.full((6, 3), np.nan))
    mock.close()
    assert mock.closed
