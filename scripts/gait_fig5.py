"""Fig. 5 analogue: left/right foot x over a 20 s table2 episode on each of
the four presets (seed 0), into docs/gait_fig5.png (`khr3hv reproduce`
draws the same figure as fig5_legs.png).

.venv/bin/python scripts/gait_fig5.py [--out docs/gait_fig5.png] [--force]
    [--duration 20] [--seed 0] [--balance none|imu]
"""

import argparse
from pathlib import Path

from khr3hv import paper


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", type=Path, default=Path("docs/gait_fig5.png"))
    ap.add_argument("--controller", default="table2")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--balance", default="none", choices=["none", "imu"])
    ap.add_argument("--duration", type=float, default=20.0, help="[s]")
    ap.add_argument("--force", action="store_true", help="overwrite --out")
    a = ap.parse_args()
    if a.out.exists() and not a.force:
        raise SystemExit(f"{a.out} exists; pass --force to overwrite it")
    runner = paper.Runner(0.0)
    runs = {
        (name, a.balance): runner.run(
            paper.gait_config(name, a.controller, a.balance, a.duration),
            [a.seed],
            trace=True,
        )
        for name in paper.PRESETS
    }
    paper.fig5(a.out, runs, seed=0, balance=a.balance)
    print(a.out)


if __name__ == "__main__":
    main()
