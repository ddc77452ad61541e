"""hexplan.pinned: the pinned variables, and commands run under them."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from hexplan.pinned import PINNED_ENVIRONMENT, main, pinned_environment, unpinned


def test_unpinned_names_what_is_missing_or_set_otherwise() -> None:
    assert unpinned(PINNED_ENVIRONMENT) == []
    assert unpinned({}) == list(PINNED_ENVIRONMENT)
    assert unpinned({**PINNED_ENVIRONMENT, "MKL_CBWR": "AUTO"}) == ["MKL_CBWR"]


def test_the_pinned_environment_keeps_the_rest() -> None:
    env = pinned_environment({"PATH": "/bin", "MKL_CBWR": "AUTO"})
    assert env["PATH"] == "/bin"
    assert unpinned(env) == []


def test_a_command_runs_under_the_pinned_variables() -> None:
    names = list(PINNED_ENVIRONMENT)
    show = f"import os, json; print(json.dumps({{k: os.environ.get(k) for k in {names!r}}}))"
    out = subprocess.run(
        [sys.executable, "-m", "hexplan.pinned", sys.executable, "-c", show],
        capture_output=True,
        text=True,
        check=True,
        env={"PATH": "/usr/bin:/bin", "MKL_CBWR": "AUTO"},
    )
    assert json.loads(out.stdout) == PINNED_ENVIRONMENT


def test_the_pinned_variables_reach_numpy_and_torch() -> None:
    """numpy reads its variable at import (no AVX-512 loops: it dispatches on these groups),
    torch its capability (on a machine without AVX-512 both hold unpinned too)."""
    probe = (
        "import numpy, torch; from numpy._core._multiarray_umath import __cpu_features__ as f;"
        "print(any(f.get(k) for k in ('X86_V4', 'AVX512_ICL', 'AVX512_SPR')),"
        " torch.backends.cpu.get_cpu_capability())"
    )
    out = subprocess.run(
        [sys.executable, "-m", "hexplan.pinned", sys.executable, "-c", probe],
        capture_output=True,
        text=True,
        check=True,
    )
    avx512, capability = out.stdout.split()
    assert avx512 == "False"
    assert capability in ("AVX2", "DEFAULT")  # DEFAULT only on a CPU without AVX2


def test_usage_and_a_missing_command(capsys: pytest.CaptureFixture[str]) -> None:
    assert main([]) == 2
    assert "usage: python -m hexplan.pinned" in capsys.readouterr().err
    assert main(["--help"]) == 0
    assert main(["/nonexistent/hexplan-no-such-command"]) == 127
    assert "cannot run '/nonexistent/hexplan-no-such-command'" in capsys.readouterr().err


def test_the_note_names_the_loose_variables_and_the_command(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from hexplan.pinned import note_if_unpinned

    for k, v in PINNED_ENVIRONMENT.items():
        monkeypatch.setenv(k, v)
    assert note_if_unpinned("hexplan validate", "the runs")
    assert capsys.readouterr().err == ""
    monkeypatch.delenv("ATEN_CPU_CAPABILITY")
    assert not note_if_unpinned("hexplan validate", "the runs")
    err = capsys.readouterr().err
    assert err.startswith("[validate] note: ATEN_CPU_CAPABILITY not pinned: the runs may differ")
    assert "python -m hexplan.pinned hexplan validate" in err
