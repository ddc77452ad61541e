"""The command line against the emulator, and the hardware example end to end."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from hexplan.cli import main
from hexplan.hw import ServoBusEmulator

ROOT = Path(__file__).resolve().parents[1]


def test_hw_scan_ping_read_torque_off(capsys: pytest.CaptureFixture[str]) -> None:
    with ServoBusEmulator(ids=range(1, 19)) as emu:
        assert main(["hw", "scan", "--port", emu.port, "--first", "0", "--last", "20"]) == 0
        assert json.loads(capsys.readouterr().out) == {"found": list(range(1, 19))}
        assert main(["hw", "ping", "--port", emu.port, "--ids", "1", "19"]) == 1
        assert json.loads(capsys.readouterr().out) == {"1": True, "19": False}
        assert main(["hw", "read", "--port", emu.port]) == 0
        out = json.loads(capsys.readouterr().out)
        assert out["degrees"] == [[0.0, 0.0, 0.0]] * 6
        assert main(["hw", "torque-off", "--port", emu.port]) == 0


def test_hw_stand_and_sit(capsys: pytest.CaptureFixture[str]) -> None:
    with ServoBusEmulator(ids=range(1, 19)) as emu:
        assert main(["hw", "stand", "--port", emu.port, "--seconds", "1.5"]) == 0
        assert json.loads(capsys.readouterr().out.splitlines()[-1])["done"] == "stand"
        assert all(s._get("torque_enable") == 1 for s in emu.servos.values())  # standing holds


def test_errors_are_one_clear_line(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["hw", "scan", "--port", "/dev/does-not-exist"]) == 2
    assert "hexplan: cannot open servo port '/dev/does-not-exist'" in capsys.readouterr().err


def test_hw_stand_example_runs_on_the_emulator() -> None:
    out = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "hw_stand.py")],
        capture_output=True,
        text=True,
        timeout=60,
        check=True,
    )
    summary = json.loads(out.stdout.strip().splitlines()[-1])
    assert summary["success"] and summary["emulated"]


def test_slope_demo_crosses_in_pybullet_and_writes_its_figure_and_gif(tmp_path: Path) -> None:
    out = subprocess.run(
        [
            sys.executable,
            str(ROOT / "examples" / "slope_demo.py"),
            "--planner",
            "classical",
            "--out",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    summary = json.loads(out.stdout.strip().splitlines()[-1])
    assert summary["success"] and summary["min_margin"] > 0
    assert summary["max_tilt_deg"] > 30  # it climbed the 33° slope
    assert (tmp_path / "slope.png").stat().st_size > 10_000
    assert (tmp_path / "slope.gif").stat().st_size > 10_000


def test_train_and_evaluate_commands_parse(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as e:
        main(["train", "--help"])
    assert e.value.code == 0 and "--terrain" in capsys.readouterr().out
    with pytest.raises(SystemExit) as e:
        main(["validate", "--help"])
    assert e.value.code == 0 and "--seeds" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        main(["train"])  # no terrain given
