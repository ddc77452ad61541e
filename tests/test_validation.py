"""The shared array checks (hexplan._validation): the compiled finiteness test, the copies."""

from __future__ import annotations

import dataclasses
import importlib
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from hexplan._validation import (
    all_finite,
    as_float_array,
    check_numbers,
    finite,
    finite_scalar,
    positive_int,
)
from hexplan.errors import InvalidInputError, NonFiniteError, ShapeError

_ENTRIES = st.floats(allow_nan=True, allow_infinity=True, width=64)


@settings(max_examples=300, deadline=None)
@given(
    hnp.arrays(np.float64, hnp.array_shapes(min_dims=0, max_dims=3, min_side=0), elements=_ENTRIES),
    st.integers(1, 3),
)
def test_finite_answers_as_numpy(a: np.ndarray, stride: int) -> None:
    """Any shape, empty, 0-d, and strided views (not contiguous) read as numpy's test."""
    assert finite(a) == bool(np.isfinite(a).all())
    if a.ndim:
        view = a[::stride]
        assert finite(view) == bool(np.isfinite(view).all())
        flat = a.reshape(-1)[::stride]
        assert all_finite(np.ascontiguousarray(flat)) == bool(np.isfinite(flat).all())


def test_finite_reads_lists_ints_and_scalars() -> None:
    assert finite([1, 2, 3]) and finite(2.0) and finite(np.int64(5)) and finite([])
    assert not finite([1.0, float("nan")]) and not finite(float("-inf"))
    assert not finite(np.array([[0.0, 1.0], [np.inf, 2.0]])[:, 0])


def test_as_float_array_names_the_bad_entry_and_copies() -> None:
    src = np.zeros((2, 3))
    out = as_float_array("feet", src, (None, 3))
    src[0, 0] = 1.0
    assert out[0, 0] == 0.0 and not out.flags.writeable
    bad = np.zeros((2, 3))
    bad[1, 2] = np.nan
    with pytest.raises(NonFiniteError, match=r"feet must be finite, got nan at index \(1, 2\)"):
        as_float_array("feet", bad, (None, 3))
    with pytest.raises(ShapeError, match=r"feet must have shape \(N, 3\), got shape \(2, 2\)"):
        as_float_array("feet", np.zeros((2, 2)), (None, 3))
    assert as_float_array("x", [np.inf], (1,), finite=False)[0] == np.inf


def test_finite_scalar_checks() -> None:
    assert finite_scalar("r", "0.5") == 0.5
    with pytest.raises(NonFiniteError, match="r must be finite"):
        finite_scalar("r", float("nan"))
    with pytest.raises(ValueError, match="r must be > 0"):
        finite_scalar("r", 0.0, positive=True)
    with pytest.raises(ValueError, match="r must be >= 0"):
        finite_scalar("r", -1e-9, nonneg=True)
    with pytest.raises(ValueError, match="r must be a number"):
        finite_scalar("r", "a")


def test_positive_int_takes_integers_of_any_type_and_nothing_else() -> None:
    assert positive_int("n", 3) == 3 and positive_int("n", np.int64(2)) == 2
    for bad in (0, -1, 2.5, 2.0, True, "3", None, math.nan):
        with pytest.raises(InvalidInputError, match="n must be an integer >= 1"):
            positive_int("n", bad)


#: Every settings dataclass with defaults for all its fields (module, class).
SETTINGS = [
    ("hexplan.planner", "GaitPlannerConfig"),
    ("hexplan.sim.quasistatic", "QuasiStaticConfig"),
    ("hexplan.sim.pybullet_world", "PyBulletConfig"),
    ("hexplan.sim.pybullet_world", "ServoLimits"),
    ("hexplan.sim.scenarios", "ScenarioLimits"),
    ("hexplan.hw.driver", "DriverConfig"),
    ("hexplan.rl.dqn", "DQNConfig"),
    ("hexplan.rl.env", "RewardConfig"),
    ("hexplan.rl.env", "GaitEnvConfig"),
    ("hexplan.terrain.foothold", "FootholdGridConfig"),
    ("hexplan.terrain.features", "FeatureConfig"),
    ("hexplan.terrain.lidar", "LidarConfig"),
    ("hexplan.phase.free_gait", "FreeGaitConfig"),
    ("hexplan.phase.posture", "PostureConfig"),
    ("hexplan.phase.swing", "SwingConfig"),
]


def _number_fields(cls: type) -> list[tuple[str, object]]:
    base = cls()
    out = []
    for f in dataclasses.fields(cls):
        v = getattr(base, f.name)
        if isinstance(v, bool):
            continue
        if isinstance(v, int | float):
            out.append((f.name, math.nan))
        elif isinstance(v, tuple) and v and all(isinstance(x, float) for x in v):
            out.append((f.name, (math.nan, *v[1:])))
    return out


@pytest.mark.parametrize(
    ("module", "name", "field", "bad"),
    [
        (m, n, f, bad)
        for m, n in SETTINGS
        for f, bad in _number_fields(getattr(importlib.import_module(m), n))
    ],
)
def test_no_setting_takes_nan(module: str, name: str, field: str, bad: object) -> None:
    """A NaN setting fails every comparison it meets, so it passed range checks written as
    ``if x < 0: raise`` and gave a silently wrong plan; every number (and every number in a
    tuple) of every settings class is now refused, naming it."""
    cls = getattr(importlib.import_module(module), name)
    cls()  # the defaults are valid
    with pytest.raises(InvalidInputError, match=rf"{field}"):
        cls(**{field: bad})


def test_check_numbers_ranges() -> None:
    @dataclasses.dataclass
    class S:
        rate: float = 1.0
        gap: float = 0.0
        n: int = 1
        k: int = 0

        def __post_init__(self) -> None:
            check_numbers(self, positive=("rate",), nonneg=("gap",), counts=("n",), counts0=("k",))

    S(gap=math.inf)  # inf: "off", where a field says so
    S(k=np.int64(3))  # type: ignore[arg-type]
    for kw, match in [
        ({"rate": 0.0}, "S.rate must be > 0"),
        ({"rate": math.inf}, "S.rate must be finite"),
        ({"gap": -0.1}, "S.gap must be >= 0"),
        ({"n": 0}, "S.n must be an integer >= 1"),
        ({"n": 1.5}, "S.n must be an integer >= 1"),
        ({"k": -1}, "S.k must be an integer >= 0"),
        ({"k": 0.0}, "S.k must be an integer >= 0"),
    ]:
        with pytest.raises(InvalidInputError, match=match):
            S(**kw)  # type: ignore[arg-type]
