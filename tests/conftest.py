"""Shared fixtures: one default robot per session (building the Pinocchio model is not free)."""

from __future__ import annotations

import pytest

from hexplan.model import Hexapod


@pytest.fixture(scope="session")
def robot() -> Hexapod:
    return Hexapod()
