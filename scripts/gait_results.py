"""Measured gait results per preset (docs/gait.md): 5 seeds, 10 s each.

.venv/bin/python scripts/gait_results.py [--controller table2] [--seeds 5] [--first 0]
    [--duration 10]
"""

import argparse
import time

import numpy as np

from khr3hv import episode, robot
from khr3hv.mcu import ADCConfig

G = 9.81  # [m/s^2]
PRESETS = ("smooth-hard", "smooth-soft", "non-smooth-hard", "non-smooth-soft")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--controller", default="table2")
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--first", type=int, default=0, help="first seed")
    ap.add_argument("--nthread", type=int, default=0)
    ap.add_argument("--duration", type=float, default=10.0, help="[s]")
    a = ap.parse_args()
    print(
        "| preset | falls | steps (min/mean) | distance m (min/mean) "
        "| mean step s | mean transit delay ms | landing speed mm/s "
        "| tau_n = W / v ms | wall s |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for name in PRESETS:
        cfg = episode.EpisodeConfig(
            terrain=name,
            controller=a.controller,
            adc=ADCConfig(noise=0.005),
            duration=a.duration,
        )
        t = time.perf_counter()
        r = episode.run(cfg, seeds=range(a.first, a.first + a.seeds), nthread=a.nthread)
        s, m = r.summary(), r.metrics
        # the paper's estimate: W the ground's sinkage under the robot's
        # weight on one foot (m g / k_g), v the measured landing speed
        w = robot.MASS * G / r.terrains[0]["stiffness"]
        v = float(np.nanmean(m["mean_land_speed_m_s"]))
        print(
            f"| {name} | {s['falls']}/{s['episodes']} | {s['steps_min']} / "
            f"{s['steps_mean']:.1f} | {s['distance_min_m']:.3f} / "
            f"{s['distance_mean_m']:.3f} | {s['mean_step_s']:.2f} | "
            f"{1e3 * np.nanmean(m['mean_transit_delay_s']):.1f} | "
            f"{1e3 * v:.1f} | {1e3 * w / v:.1f} | "
            f"{time.perf_counter() - t:.0f} |",
            flush=True,
        )


if __name__ == "__main__":
    main()
