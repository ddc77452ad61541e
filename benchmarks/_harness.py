"""A small timing harness: best-of-repeats per call, printed beside the DESIGN.md budget."""

from __future__ import annotations

import json
import os
import timeit
from collections.abc import Callable
from dataclasses import asdict, dataclass

RESULTS: list[Result] = []


@dataclass
class Result:
    name: str
    measured: float
    budget: float
    unit: str
    higher_is_better: bool = False
    reference: str = ""  # set where DESIGN.md has no budget: what the figure is compared with

    @property
    def ok(self) -> bool:
        return (
            self.measured >= self.budget if self.higher_is_better else self.measured <= self.budget
        )

    def line(self) -> str:
        op = "≥" if self.higher_is_better else "≤"
        if self.reference:
            return (
                f"{self.name:<52} {self.measured:>12,.2f} {self.unit:<10} "
                f"no DESIGN.md budget; vs {self.reference} {op} {self.budget:,.0f} {self.unit}"
            )
        verdict = "ok" if self.ok else "OVER BUDGET"
        return (
            f"{self.name:<52} {self.measured:>12,.2f} {self.unit:<10} "
            f"budget {op} {self.budget:,.0f} {self.unit:<10} {verdict}"
        )


def per_call_us(fn: Callable[[], object], repeat: int = 7, min_time: float = 0.2) -> float:
    """Best of ``repeat`` runs of the mean time per call [µs] (best: least disturbed)."""
    timer = timeit.Timer(fn)
    n, _ = timer.autorange()
    n = max(n, int(n * min_time / 0.2))
    return min(timer.repeat(repeat=repeat, number=n)) / n * 1e6


def report(
    name: str,
    measured: float,
    budget: float,
    unit: str,
    *,
    higher_is_better: bool = False,
    reference: str = "",
) -> Result:
    r = Result(name, measured, budget, unit, higher_is_better, reference)
    RESULTS.append(r)
    print(r.line(), flush=True)
    return r


def machine_factor() -> float:
    """Pinocchio FK of an 18-joint model here / 0.7 µs measured where the budgets were set."""
    import numpy as np
    import pinocchio as pin

    from hexplan.model import Hexapod

    model = Hexapod().model
    data = model.createData()
    q = np.zeros(model.nq)
    t = per_call_us(lambda: pin.forwardKinematics(model, data, q))
    print(
        f"{'reference: pinocchio FK, 18 joints':<52} {t:>12,.2f} µs         "
        f"(DESIGN.md measured 0.7 µs; this machine x{t / 0.7:.1f})"
    )
    return t / 0.7


def dump(path: str | None = None) -> None:
    path = path or os.environ.get("HEXPLAN_BENCH_JSON")
    if path:
        with open(path, "w") as f:
            json.dump([asdict(r) | {"ok": r.ok} for r in RESULTS], f, indent=2)
