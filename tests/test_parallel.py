"""Seeded runs in order, in this process or in spawned workers, torch on one thread."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from hexplan._parallel import one_torch_thread, run_all
from hexplan.errors import InvalidInputError


def test_results_come_back_in_task_order_for_any_jobs() -> None:
    tasks = [(3.0, 4.0), (5.0, 12.0), (8.0, 15.0)]
    seen: list[int] = []
    one = run_all(math.hypot, tasks, 1, lambda i, _: seen.append(i))
    assert one == [5.0, 13.0, 17.0] and seen == [0, 1, 2]
    seen.clear()
    assert run_all(math.hypot, tasks, 2, lambda i, _: seen.append(i)) == one
    assert sorted(seen) == [0, 1, 2]
    with pytest.raises(InvalidInputError, match="jobs must be >= 1"):
        run_all(math.hypot, tasks, 0)


def test_one_torch_thread_inside_and_the_count_restored() -> None:
    before = torch.get_num_threads()
    with one_torch_thread():
        assert torch.get_num_threads() == 1
    assert torch.get_num_threads() == before
    with pytest.raises(RuntimeError), one_torch_thread():
        raise RuntimeError("restored on errors too")
    assert torch.get_num_threads() == before


def _children(pid: int) -> list[int]:
    """The worker processes of ``pid`` (spawned by multiprocessing, not its resource tracker)."""
    out = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            ppid = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
            cmd = (d / "cmdline").read_bytes().decode(errors="replace")
        except (OSError, IndexError, ValueError):
            continue
        if ppid == pid and "spawn_main" in cmd:
            out.append(int(d.name))
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return False
    return state != "Z"


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs Linux /proc")
def test_workers_end_when_the_parent_is_killed() -> None:
    code = (
        "import time\n"
        "from hexplan._parallel import run_all\n"
        "run_all(time.sleep, [(60.0,), (60.0,)], 2)\n"
    )
    parent = subprocess.Popen([sys.executable, "-c", code])
    try:
        deadline = time.monotonic() + 60.0
        workers: list[int] = []
        while len(workers) < 2 and time.monotonic() < deadline:
            time.sleep(0.2)
            workers = _children(parent.pid)
        assert len(workers) == 2, "the two workers did not start"
        time.sleep(1.0)  # past their initializer
        parent.send_signal(signal.SIGKILL)
        parent.wait()
        deadline = time.monotonic() + 10.0
        while any(_alive(w) for w in workers) and time.monotonic() < deadline:
            time.sleep(0.2)
        assert not any(_alive(w) for w in workers), "workers outlived their parent"
    finally:
        if parent.poll() is None:
            parent.kill()
        for w in _children(parent.pid):
            os.kill(w, signal.SIGKILL)
