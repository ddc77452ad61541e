"""Hardware-path benchmarks: encoding a SYNC_WRITE of 18 goals, one control cycle on the emulator,
and the wire time of that cycle at 1 Mbps (DESIGN.md sets no budget; a 50 Hz cycle is 20 ms)."""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from _harness import per_call_us, report

from hexplan.hw import Calibration, ServoBus, ServoBusEmulator
from hexplan.hw.protocol import sync_read_packet, sync_write_packet
from hexplan.model import Hexapod


def main() -> None:
    robot = Hexapod()
    cal = Calibration.default(robot.lower, robot.upper)
    q = robot.neutral_configuration()
    ids = list(cal.ids)
    with ServoBusEmulator(ids=ids) as emu, ServoBus(emu.port) as bus:
        goals = cal.ticks_from_radians(q)
        data = {sid: bus._encode("goal_position", t)[1] for sid, t in goals.items()}
        report(
            "encode SYNC_WRITE, 18 goals (packet only)",
            per_call_us(lambda: sync_write_packet(42, 2, data)),
            100,
            "µs",
            reference="a tenth of the 1 ms planning cycle",
        )
        report(
            "radians → ticks → SYNC_WRITE packet, 18 joints",
            per_call_us(
                lambda: sync_write_packet(
                    42,
                    2,
                    {
                        s: bus._encode("goal_position", t)[1]
                        for s, t in cal.ticks_from_radians(q).items()
                    },
                )
            ),
            100,
            "µs",
            reference="a tenth of the 1 ms planning cycle",
        )

        def cycle() -> None:
            bus.sync_write_positions(cal.ticks_from_radians(q))
            bus.sync_read_positions(ids)

        for _ in range(20):
            cycle()
        n = 300
        t0 = time.perf_counter()
        for _ in range(n):
            cycle()
        report(
            "control cycle on the emulator (write 18 + SYNC_READ 18)",
            (time.perf_counter() - t0) / n * 1e3,
            20,
            "ms",
            reference="a 50 Hz control cycle",
        )
    # wire time at 1 Mbps: 10 bits a byte (start, 8 data, stop); replies are 8-byte status packets
    w = len(sync_write_packet(42, 2, data))
    r = len(sync_read_packet(56, 2, ids))
    replies = 18 * 8
    bits = 10 * (w + r + replies)
    report(
        f"wire time per cycle at 1 Mbps ({w} + {r} + {replies} bytes)",
        bits / 1e6 * 1e3,
        20,
        "ms",
        reference="a 50 Hz control cycle",
    )


if __name__ == "__main__":
    main()
