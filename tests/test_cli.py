"""The command line against the emulator, and the hardware example end to end."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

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
        assert emu.settle() and all(emu.torque_enabled().values())  # standing holds


def test_hw_walk(capsys: pytest.CaptureFixture[str]) -> None:
    with ServoBusEmulator(ids=range(1, 19)) as emu:
        argv = ["hw", "walk", "--port", emu.port, "--planner", "tripod", "--distance", "0.06"]
        assert main([*argv, "--steps", "4"]) == 0
        assert emu.settle() and not any(emu.torque_enabled().values())  # sat down
    out = capsys.readouterr().out.splitlines()
    summary = json.loads(out[-1])
    assert summary["success"] and summary["distance_m"] >= 0.06
    assert out[0].startswith("step 1: tripod")


def test_errors_are_one_clear_line(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["hw", "scan", "--port", "/dev/does-not-exist"]) == 2
    assert "hexplan: cannot open servo port '/dev/does-not-exist'" in capsys.readouterr().err
    with ServoBusEmulator(ids=range(1, 19)) as emu:
        assert main(["hw", "walk", "--port", emu.port, "--distance", "-0.2"]) == 2
        assert emu.settle() and emu.packets() == []  # refused before the robot moved
    assert "hexplan: distance must be > 0, got -0.2" in capsys.readouterr().err
    # refused before the port is opened (else: "cannot open servo port")
    assert main(["hw", "stand", "--port", "/dev/does-not-exist", "--seconds", "nan"]) == 2
    assert "hexplan: --seconds must be finite, got nan" in capsys.readouterr().err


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


def test_hw_walk_example_walks_the_planner_on_the_emulator() -> None:
    """The planner's steps through the driver to 18 emulated servos, paced in wall time and
    within the driver's rate limit, the body's pose from leg odometry: it gets there, the
    odometry where the plan put the body, the joints near the last target."""
    out = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "hw_walk.py"), "--planner", "tripod",
         "--distance", "0.06", "--steps", "4"],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr[-2000:]
    summary = json.loads(out.stdout.strip().splitlines()[-1])
    assert summary["success"] and summary["emulated"] and summary["driver_fault"] == ""
    assert summary["distance_m"] >= 0.06 and summary["steps"] <= 4
    assert summary["odometry_vs_plan_mm"] < 2.0 and summary["joint_lag_rad"] < 0.05
    assert summary["wall_time_s"] >= 0.6 * summary["steps"]  # paced: each step's 0.6 s


def run_demo_script(name: str, out: Path, *args: str) -> dict[str, Any]:
    """``examples/NAME_demo.py --out OUT ARGS`` in a fresh process; its JSON summary (the
    demo exits 0 only when the robot crossed)."""
    done = subprocess.run(
        [sys.executable, str(ROOT / "examples" / f"{name}_demo.py"), "--out", str(out), *args],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    summary: dict[str, Any] = json.loads(done.stdout.strip().splitlines()[-1])
    return summary


def test_slope_demo_crosses_in_pybullet_and_writes_its_figure_and_gif(tmp_path: Path) -> None:
    summary = run_demo_script("slope", tmp_path, "--planner", "classical")
    assert summary["success"] and summary["min_margin"] > 0
    assert summary["max_tilt_deg"] > 30  # it climbed the 33° slope
    assert 0 < summary["max_off_path_m"] < 0.06  # the classical planner keeps near its path
    assert (tmp_path / "slope.png").stat().st_size > 10_000
    assert (tmp_path / "slope.gif").stat().st_size > 10_000


def test_course_demo_crosses_every_feature_with_the_learned_planner(tmp_path: Path) -> None:
    """The course demo's default: slope, trench, step up and step down in one run, policies
    switched as each is recognized (until commit c2bb326 it failed at the step down: the
    slope passed 1.9 m before was still taken to be underfoot while the body pitched; until
    the planner recorded features seen from inside another's zone, the trench and the step
    down went unremembered and the fallbacks walked them)."""
    summary = run_demo_script("course", tmp_path)
    assert summary["success"] and summary["min_margin"] > 0
    used = set(summary["chosen_by"])
    assert {"learned:slope", "learned:trench", "learned:step_up", "learned:step_down"} <= used
    assert (tmp_path / "course.png").stat().st_size > 10_000


def test_train_and_evaluate_commands_parse(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as e:
        main(["train", "--help"])
    assert e.value.code == 0 and "--terrain" in capsys.readouterr().out
    with pytest.raises(SystemExit) as e:
        main(["validate", "--help"])
    assert e.value.code == 0 and "--seeds" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        main(["train"])  # no terrain given
