"""Shared fixtures: one default robot per session (building the Pinocchio model is not free)."""

from __future__ import annotations

import pytest
from hypothesis import settings

from hexplan.model import Hexapod

# property tests draw the same examples on every run and machine: the suite is deterministic
settings.register_profile("hexplan", derandomize=True)
settings.load_profile("hexplan")


@pytest.fixture(scope="session")
def robot() -> Hexapod:
    return Hexapod()
