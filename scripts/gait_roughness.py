"""Fall rate against ground roughness (README, docs/gait.md): the non-smooth
presets' height field (l = 3 cm, flat for x <= 5 cm) with its RMS height
varied; table2 and open-loop, each with and without the IMU balance layer,
on the same seeds; a table on stdout with the RMS height at which each
reaches 50 % falls (linear between points), and a figure.

.venv/bin/python scripts/gait_roughness.py [--amplitudes 0 1 2 3 4 5]
    [--preset non-smooth-hard] [--seeds 20] [--duration 20] [--nthread 0]
    [--balance none imu] [--out docs/gait_roughness.png] [--force]
"""

import argparse
from pathlib import Path

import numpy as np

from khr3hv import episode, paper, terrains


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument(
        "--amplitudes",
        type=float,
        nargs="+",
        default=[0, 1, 2, 3, 4, 5],
        help="[mm]",
    )
    ap.add_argument(
        "--preset",
        default="non-smooth-hard",
        choices=["non-smooth-hard", "non-smooth-soft"],
    )
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--balance", nargs="+", default=["none", "imu"])
    ap.add_argument("--controllers", nargs="+", default=list(paper.CONTROLLERS))
    ap.add_argument("--duration", type=float, default=20.0, help="[s]")
    ap.add_argument("--nthread", type=int, default=0)
    ap.add_argument("--out", type=Path, default=Path("docs/gait_roughness.png"))
    ap.add_argument("--force", action="store_true", help="overwrite --out")
    a = ap.parse_args()
    if a.out.exists() and not a.force:
        ap.error(f"--out {a.out} exists; pass --force to overwrite it")
    base = terrains.get(a.preset)
    print(
        f"{a.preset} height field, flat for x <= {base.flat_start} m, "
        f"l = {base.correlation_length} m, {a.duration:g} s, seeds 0..{a.seeds - 1}"
    )
    print("| RMS height mm | controller | balance | falls | speed m/s (median) |")
    print("|---|---|---|---|---|")
    combos = [(c, b) for c in a.controllers for b in a.balance]
    rate = {k: [] for k in combos}
    for amp in a.amplitudes:
        ground = paper.rough_ground(amp, a.preset)
        for ctl, bal in combos:
            cfg = paper.gait_config(ground, ctl, bal, a.duration)
            m = episode.run(cfg, seeds=range(a.seeds), nthread=a.nthread).metrics
            falls = int(m["fell"].sum())
            rate[ctl, bal].append(falls / a.seeds)
            print(
                f"| {amp:g} | {ctl} | {bal} | {falls}/{a.seeds} | "
                f"{np.median(m['distance_m']) / a.duration:.3f} |",
                flush=True,
            )
    print("| controller | balance | RMS height at 50 % falls mm |")
    print("|---|---|---|")
    for (ctl, bal), r in rate.items():
        h = paper.half_rate(a.amplitudes, r)
        h = f"> {a.amplitudes[-1]:g}" if h == float("inf") else f"{h:.2f}"
        print(f"| {ctl} | {bal} | {h} |")
    paper.fig_roughness(a.out, a.amplitudes, rate, a.seeds, a.duration, a.preset)
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
