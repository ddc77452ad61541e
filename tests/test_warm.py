"""The warm run (hexplan.warm): the planner's kernels compiled beside a first run."""

from __future__ import annotations

import subprocess
import sys
import time

import pytest

from hexplan import warm
from hexplan._jit import is_cached


def test_it_is_needed_only_with_a_second_core_and_kernels_to_compile(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr(warm, "_cores", lambda: 2)
    monkeypatch.setattr("hexplan._jit.is_cached", lambda fn: False)
    assert warm.needed()
    monkeypatch.setattr("hexplan._jit.is_cached", lambda fn: True)
    assert not warm.needed() and warm.start() is None  # all cached: nothing started
    monkeypatch.setattr("hexplan._jit.is_cached", lambda fn: False)
    monkeypatch.setattr(warm, "_cores", lambda: 1)
    assert not warm.needed() and warm.start() is None  # one core: nothing to run it on


def test_the_cores_are_this_processs() -> None:
    assert 1 <= warm._cores() <= (warm.os.cpu_count() or 1)


def test_a_warm_run_compiles_the_planners_kernels() -> None:
    warm.warm(steps=1)
    assert all(is_cached(k) for k in warm._kernels())


def test_a_warm_run_ends_with_its_parent() -> None:
    """Started for a process that is gone (no such parent), it ends at once, with 1."""
    t = time.monotonic()
    done = subprocess.run(
        [sys.executable, "-m", "hexplan.warm", "--parent", "999999999"], timeout=120, check=False
    )
    assert done.returncode == 1 and time.monotonic() - t < 60


def test_stop_ends_a_running_warm_run(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(warm, "needed", lambda: True)
    process = warm.start()
    assert process is not None and process.poll() is None
    warm.stop(process)
    assert process.returncode is not None
    warm.stop(process)  # again: nothing to do
    warm.stop(None)


def test_a_warm_run_that_cannot_start_leaves_the_run_to_compile_alone(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    def no_interpreter(*_: object, **__: object) -> None:
        raise FileNotFoundError("no such interpreter")

    monkeypatch.setattr(warm, "needed", lambda: True)
    monkeypatch.setattr(warm.subprocess, "Popen", no_interpreter)
    assert warm.start() is None
