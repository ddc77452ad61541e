"""Independent seeded runs, in this process or in spawned worker processes.

Both ways run torch on one thread, as training does: the greedy actions are then the ones
training validated, whatever ``jobs`` is, and two workers on two cores do not oversubscribe
them (torch's default pool of one thread per core made a pybullet run with the policy ~40 %
slower beside another).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from typing import Any, TypeVar

from hexplan.errors import InvalidInputError

__all__ = ["one_torch_thread", "run_all"]

R = TypeVar("R")


@contextmanager
def one_torch_thread() -> Iterator[None]:
    """torch on one intra-op thread inside the block (the previous count restored after)."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def _worker_init(parent: int | None = None) -> None:
    import torch

    torch.set_num_threads(1)
    if parent is not None:
        _exit_with(parent)


def _exit_with(parent: int, period: float = 0.5) -> None:
    """End this worker once ``parent`` is gone: a killed ``validate`` or ``evaluate`` leaves
    no idle workers behind (Ctrl-C reaches them all; SIGTERM or SIGKILL reaches the parent only)."""
    import threading
    import time

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(period)
        os._exit(1)

    threading.Thread(target=watch, name="hexplan-parent-watch", daemon=True).start()


def run_all(
    fn: Callable[..., R],
    tasks: Sequence[tuple[Any, ...]],
    jobs: int = 1,
    on_done: Callable[[int, R], None] | None = None,
) -> list[R]:
    """``fn(*task)`` for every task, in order; ``jobs`` > 1 runs them in that many spawned
    processes (not forked: a fork after torch's thread pool ran can hang the child).
    ``on_done(i, result)`` runs as each finishes."""
    if jobs < 1:
        raise InvalidInputError(f"jobs must be >= 1, got {jobs}")
    done: dict[int, R] = {}
    if jobs == 1:
        with one_torch_thread():
            for i, task in enumerate(tasks):
                done[i] = fn(*task)
                if on_done is not None:
                    on_done(i, done[i])
        return [done[i] for i in range(len(tasks))]
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(
        max_workers=jobs, mp_context=ctx, initializer=_worker_init, initargs=(os.getpid(),)
    ) as pool:
        futures = {pool.submit(fn, *task): i for i, task in enumerate(tasks)}
        for f in as_completed(futures):
            i = futures[f]
            done[i] = f.result()
            if on_done is not None:
                on_done(i, done[i])
    return [done[i] for i in range(len(tasks))]
