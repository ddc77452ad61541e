"""HexapodDriver: the hardware JointBackend, with every safety between the planner and the servos.

Joint angles become ticks through the calibration; every command is clamped to the joint limits
and rate-limited; NaN joints hold their last command; the first commands ramp from the measured
positions; a host-side watchdog holds or sits the robot down and releases torque when commands
stop; repeated bus failures or bad voltage/temperature latch a fault; an e-stop latches and
broadcasts torque off.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from hexplan._validation import FloatArray, as_float_array, check_numbers, finite_scalar
from hexplan.errors import InvalidInputError, ServoError
from hexplan.hw.bus import ServoBus
from hexplan.hw.calibration import Calibration
from hexplan.hw.protocol import BROADCAST_ID
from hexplan.model.backend import JointState

__all__ = ["DriverConfig", "HexapodDriver"]


@dataclass(frozen=True, slots=True)
class DriverConfig:
    """Safety settings.

    Attributes:
        max_step: Largest change of any joint per command [rad] (the rate limit per cycle).
        watchdog_timeout: Commands must arrive at least this often once started [s].
        watchdog_action: ``"sit"`` (ramp to ``sit_pose``) or ``"hold"``, then torque off.
        hold_time: How long ``"hold"`` holds before releasing [s].
        ramp_period: Command period of the sit ramp [s].
        max_consecutive_failures: Bus failures in a row tolerated before the driver faults.
        failure_time_budget: Or: how long a run of failures may last before it faults [s].
        min_voltage: Lowest supply voltage accepted by :meth:`monitor` [V].
        max_temperature: Hottest servo accepted by :meth:`monitor` [°C].
    """

    max_step: float = 0.05
    watchdog_timeout: float = 0.3
    watchdog_action: Literal["sit", "hold"] = "sit"
    hold_time: float = 0.5
    ramp_period: float = 0.02
    max_consecutive_failures: int = 3
    failure_time_budget: float = 0.5
    min_voltage: float = 6.5
    max_temperature: float = 65.0

    def __post_init__(self) -> None:
        # a NaN rate limit would command NaN, a zero one never reach the sitting pose, a
        # negative watchdog fire at once: each is refused here, before a driver holds it
        for name in ("hold_time", "min_voltage", "max_temperature"):  # finite: no "off"
            finite_scalar(f"DriverConfig.{name}", getattr(self, name), nonneg=name == "hold_time")
        check_numbers(
            self,
            positive=("max_step", "watchdog_timeout", "ramp_period", "failure_time_budget"),
            counts=("max_consecutive_failures",),
        )
        if self.watchdog_action not in ("sit", "hold"):
            raise InvalidInputError(
                f"watchdog_action must be 'sit' or 'hold', got {self.watchdog_action!r}"
            )


@dataclass
class DriverStatus:
    """What the driver went through (mutable, read it for diagnostics)."""

    started: bool = False
    estopped: bool = False
    fault: str = ""
    watchdog_fired_at: float | None = None
    consecutive_failures: int = 0
    first_failure_at: float | None = None
    nan_commands: int = 0
    clamped_commands: int = 0
    rate_limited_commands: int = 0
    events: list[str] = field(default_factory=list)


class HexapodDriver:
    """Drives 18 servos on a :class:`ServoBus` as a ``JointBackend`` (send, read, close).

    The servos move in wall time (:attr:`realtime`): ``GaitPlanner.run`` sends a plan's
    targets to it one control period apart, within its rate limit (:attr:`max_step`). With
    no pose sensor on the robot, the run's ``observe`` is :class:`~hexplan.model.LegOdometry`'s.

    Args:
        bus: The bus.
        calibration: Joint ↔ tick mapping and joint limits.
        config: Safety settings.
        sit_pose: (6, 3) joint angles of the sitting posture [rad] (for the watchdog's sit);
            default: the calibration's limit midpoints.
    """

    #: A back-end that moves in wall time: a run paces its targets (``GaitPlanner.run``).
    realtime = True

    @property
    def max_step(self) -> float:
        """The most any joint moves per command [rad] (the rate limit,
        ``DriverConfig.max_step``): ``GaitPlanner.run`` spaces a plan's targets within it."""
        return self.config.max_step

    def __init__(
        self,
        bus: ServoBus,
        calibration: Calibration,
        config: DriverConfig | None = None,
        *,
        sit_pose: Any = None,
    ) -> None:
        self.bus = bus
        self.calibration = calibration
        self.config = config or DriverConfig()
        self.lower, self.upper = calibration.lower, calibration.upper
        sp = (
            0.5 * (self.lower + self.upper)
            if sit_pose is None
            else np.asarray(sit_pose, dtype=float)
        )
        if sp.shape != (6, 3) or not np.all(np.isfinite(sp)):
            raise InvalidInputError(f"sit_pose must be a finite (6, 3) array, got shape {sp.shape}")
        self.sit_pose = np.clip(sp, self.lower, self.upper)
        self.status = DriverStatus()
        self._lock = threading.RLock()
        self._last: FloatArray = self.sit_pose.copy()
        self._last_send = 0.0
        self._stop = threading.Event()
        self._watchdog: threading.Thread | None = None

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> JointState:
        """Read where the joints are, make that the last command, torque on, arm the watchdog."""
        with self._lock:
            if self.status.estopped:
                raise ServoError(f"e-stop latched ({self.status.fault}); call reset_estop() first")
            state = self._read_present()
            self._last = np.clip(state.q, self.lower, self.upper)
            # the goal of every servo is its present position before torque goes on
            self._write_goals(self._last)
            for sid in self.calibration.ids:
                self.bus.torque(sid, True)
            self.status.started = True
            self.status.watchdog_fired_at = None
            self.status.consecutive_failures = 0
            self._last_send = time.monotonic()
            self._event("started")
        if self._watchdog is None or not self._watchdog.is_alive():
            self._stop.clear()
            self._watchdog = threading.Thread(
                target=self._watch, name="hexapod-watchdog", daemon=True
            )
            self._watchdog.start()
        return state

    def close(self, *, release: bool = True) -> None:
        """Stop the watchdog and (by default) release torque. The bus stays open."""
        self._stop.set()
        if self._watchdog is not None:
            self._watchdog.join(timeout=1.0)
        with self._lock:
            if release:
                self._torque_off_all()
            self.status.started = False
            self._event("closed")

    def __enter__(self) -> HexapodDriver:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ JointBackend
    def send(self, q: Any) -> None:
        """Command joint angles (6, 3) [rad] through the clamp, the NaN guard and the rate limit."""
        qa = as_float_array("q", q, (6, 3), finite=False)  # a non-finite joint holds
        with self._lock:
            self._require_running()
            self._command(qa)
            self._last_send = time.monotonic()

    def read(self) -> JointState:
        """Measured joint angles [rad]; bus failures count toward the fault policy."""
        with self._lock:
            state: JointState = self._guard(self._read_present)
            return state

    # ------------------------------------------------------------------ safety
    def estop(self, reason: str = "e-stop") -> None:
        """Latch and broadcast torque off (twice, as the broadcast gets no reply)."""
        with self._lock:
            self.status.estopped = True
            self.status.fault = self.status.fault or reason
            self.status.started = False
            self._event(f"e-stop: {reason}")
            for _ in range(2):
                try:
                    self.bus.torque(BROADCAST_ID, False)
                except ServoError:  # pragma: no cover - the port itself failed
                    pass

    def reset_estop(self) -> None:
        """Clear the latch; torque stays off until :meth:`start`."""
        with self._lock:
            self.status.estopped = False
            self.status.fault = ""
            self._event("e-stop reset")

    def monitor(self) -> dict[int, tuple[float, float]]:
        """Supply voltage [V] and temperature [°C] of every servo; out of range latches a fault."""
        out = {}
        with self._lock:
            for sid in self.calibration.ids:
                v = self._guard(lambda s=sid: self.bus.read_register(s, "present_voltage")) / 10.0
                t = float(
                    self._guard(lambda s=sid: self.bus.read_register(s, "present_temperature"))
                )
                out[sid] = (v, t)
                if v < self.config.min_voltage:
                    self.estop(f"servo {sid} supply {v:.1f} V below {self.config.min_voltage} V")
                elif t > self.config.max_temperature:
                    self.estop(f"servo {sid} at {t:.0f} °C above {self.config.max_temperature} °C")
        return out

    def sit(self) -> None:
        """Ramp to the sitting posture within the rate limit, then release torque."""
        with self._lock:
            self._require_running()
            self._ramp_to(self.sit_pose)
            self._torque_off_all()
            self.status.started = False
            self._event("sat down")

    # ------------------------------------------------------------------ internals
    def _require_running(self) -> None:
        if self.status.estopped:
            raise ServoError(
                f"e-stop latched ({self.status.fault}); call reset_estop() and start()"
            )
        if self.status.watchdog_fired_at is not None:
            raise ServoError(
                "the watchdog stopped the robot (commands stopped arriving); call start()"
            )
        if not self.status.started:
            raise ServoError("the driver is not started; call start() first")

    def _command(self, qa: FloatArray) -> None:
        target = qa.copy()
        bad = ~np.isfinite(target)
        if bad.any():
            self.status.nan_commands += 1
            target[bad] = self._last[bad]  # a non-finite joint holds where it is
        clipped = np.clip(target, self.lower, self.upper)
        if np.any(clipped != target):
            self.status.clamped_commands += 1
        step = np.clip(clipped - self._last, -self.config.max_step, self.config.max_step)
        if np.any(step != clipped - self._last):
            self.status.rate_limited_commands += 1
        cmd = np.clip(self._last + step, self.lower, self.upper)
        self._guard(lambda: self._write_goals(cmd))
        self._last = cmd

    def _ramp_to(self, goal: FloatArray) -> None:
        while np.max(np.abs(goal - self._last)) > 1e-9:
            self._command(goal)
            time.sleep(self.config.ramp_period)

    def _write_goals(self, q: FloatArray) -> None:
        self.bus.sync_write_positions(self.calibration.ticks_from_radians(q))

    def _read_present(self) -> JointState:
        ticks = self.bus.sync_read_positions(self.calibration.ids)
        return JointState(self.calibration.radians_from_ticks(ticks), time.monotonic())

    def _guard(self, fn: Any) -> Any:
        """Run a bus call under the fault policy: tolerate transients, fault after N in a row."""
        try:
            out = fn()
        except ServoError as e:
            st = self.status
            now = time.monotonic()
            st.consecutive_failures += 1
            st.first_failure_at = st.first_failure_at or now
            self._event(f"bus failure {st.consecutive_failures}: {e}")
            if st.consecutive_failures >= self.config.max_consecutive_failures:
                self.estop(f"{st.consecutive_failures} bus failures in a row, last: {e}")
            elif now - st.first_failure_at > self.config.failure_time_budget:
                self.estop(
                    f"bus failing for {(now - st.first_failure_at) * 1e3:.0f} ms "
                    f"(budget {self.config.failure_time_budget * 1e3:.0f} ms), last: {e}"
                )
            raise
        self.status.consecutive_failures = 0
        self.status.first_failure_at = None
        return out

    def _torque_off_all(self) -> None:
        try:
            self.bus.torque(BROADCAST_ID, False)
        except ServoError:  # pragma: no cover - the port itself failed
            pass

    def _watch(self) -> None:
        period = min(0.01, self.config.watchdog_timeout / 4)
        while not self._stop.wait(period):
            with self._lock:
                if not self.status.started or self.status.estopped:
                    continue
                late = time.monotonic() - self._last_send
                if late <= self.config.watchdog_timeout:
                    continue
                self.status.watchdog_fired_at = time.monotonic()
                self._event(f"watchdog: no command for {late * 1e3:.0f} ms")
                try:
                    if self.config.watchdog_action == "sit":
                        self._ramp_to(self.sit_pose)
                    else:
                        time.sleep(self.config.hold_time)
                except ServoError:
                    pass
                self._torque_off_all()
                self.status.started = False
                self._event("watchdog: torque released")

    def _event(self, text: str) -> None:
        self.status.events.append(f"{time.monotonic():.3f} {text}")
