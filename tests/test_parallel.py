"""Seeded runs in order, in this process or in spawned workers, torch on one thread."""

from __future__ import annotations

import math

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
