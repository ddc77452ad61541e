"""Shared fixtures: one default robot per session (building the Pinocchio model is not free)."""

from __future__ import annotations

from pathlib import Path

import pytest
from hypothesis import settings

import hexplan
from hexplan._jit import drop_stale_kernels
from hexplan.model import Hexapod

# the tests' own kernels inline the package's helpers: their caches go when either changes
drop_stale_kernels(Path(__file__).parent, Path(hexplan.__file__).parent)

# property tests draw the same examples on every run and machine: the suite is deterministic
settings.register_profile("hexplan", derandomize=True)
settings.load_profile("hexplan")


@pytest.fixture(scope="session")
def robot() -> Hexapod:
    return Hexapod()
