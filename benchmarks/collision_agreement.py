"""FCL capsules against the paper's eq. 18 segment test on random leg poses; where they differ."""

from __future__ import annotations

import argparse

import numpy as np

from hexplan.model import BodyPose, Hexapod
from hexplan.terrain import LegTerrainCollision, Terrain, segment_collision


def terrains() -> list[Terrain]:
    return [
        Terrain.step(0.08, start=0.3),
        Terrain.step(-0.08, start=0.3),
        Terrain.trench(0.1, start=0.3),
        Terrain.rough(0.04, seed=3),
    ]


def agreement(robot: Hexapod, n: int = 1000, seed: int = 0) -> dict[str, float]:
    """Random stance-like poses near the ground; per-leg verdicts of both tests compared.

    Eq. 18 looks at the lower leg only, so FCL checks the tibia capsule only here.
    """
    rng = np.random.default_rng(seed)
    both = fcl_only = eq18_only = neither = 0
    for t in terrains():
        checker = LegTerrainCollision(robot, t, links=("tibia",))
        for _ in range(n // 4):
            body = BodyPose(
                position=(rng.uniform(-0.1, 0.5), rng.uniform(-0.05, 0.05), rng.uniform(0.06, 0.2)),
                rpy=rng.uniform(-0.1, 0.1, 3),
            )
            q = np.clip(
                robot.neutral_configuration() + rng.normal(0, 0.3, (6, 3)), robot.lower, robot.upper
            )
            a = checker.check(q, body, distance=False).colliding
            b = segment_collision(robot, t, q, body)
            both += int(np.sum(a & b))
            fcl_only += int(np.sum(a & ~b))
            eq18_only += int(np.sum(~a & b))
            neither += int(np.sum(~a & ~b))
    total = both + fcl_only + eq18_only + neither
    return {
        "legs": total,
        "agreement": (both + neither) / total,
        "both": both,
        "fcl_only": fcl_only,
        "eq18_only": eq18_only,
        "neither": neither,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("n", nargs="?", type=int, default=2000)
    s = agreement(Hexapod(), ap.parse_args().n)
    print(f"legs checked: {s['legs']}, agreement {100 * s['agreement']:.1f}%")
    print(
        f"  both collide {s['both']}, neither {s['neither']}, "
        f"FCL only {s['fcl_only']}, eq. 18 only {s['eq18_only']}"
    )


if __name__ == "__main__":
    main()
