"""The JointBackend protocol that simulation and hardware back-ends implement, and a mock."""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

from hexplan._validation import FloatArray, as_float_array

__all__ = ["JointBackend", "JointState", "MockBackend"]


@dataclass(frozen=True, slots=True, eq=False)
class JointState:
    """Measured joint angles (6, 3) [rad] at ``timestamp`` (``time.monotonic()``) [s]."""

    q: FloatArray
    timestamp: float


@runtime_checkable
class JointBackend(Protocol):
    """What the planner drives: send joint targets, read joint state, close.

    A back-end that moves in wall time (hardware) says so with a true ``realtime``
    attribute: ``GaitPlanner.run`` then sends the targets a control period apart. A
    simulator's ``send`` advances its own clock by the period, and it has none (or False).
    A back-end with a rate limit says how far a joint may move per target with a
    ``max_step`` attribute [rad]: the run spaces the plan's targets within it.
    """

    def send(self, q: Any) -> None:
        """Command joint targets (6, 3) [rad]."""
        ...

    def read(self) -> JointState:
        """The latest measured joint angles."""
        ...

    def close(self) -> None:
        """Stop, and release what the back-end holds."""
        ...


class MockBackend:
    """A dependency-free back-end: the joints reach every command at once, clamped to limits."""

    def __init__(self, lower: Any, upper: Any, q0: Any | None = None) -> None:
        self.lower = as_float_array("lower", lower, (6, 3))
        self.upper = as_float_array("upper", upper, (6, 3))
        start = np.zeros((6, 3)) if q0 is None else as_float_array("q0", q0, (6, 3))
        self._q = np.clip(start, self.lower, self.upper)
        self.commands: list[FloatArray] = []
        self.closed = False

    def send(self, q: Any) -> None:
        qa = np.clip(as_float_array("q", q, (6, 3)), self.lower, self.upper)
        self.commands.append(qa)
        self._q = qa

    def read(self) -> JointState:
        return JointState(self._q.copy(), time.monotonic())

    def close(self) -> None:
        self.closed = True
