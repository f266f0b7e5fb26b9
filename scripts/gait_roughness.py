"""Fall rate against ground roughness (docs/gait.md): the non-smooth
presets' height field with its RMS height varied and a small flat start, so
the whole walk is on bumps; table2 and open-loop, same seeds.

.venv/bin/python scripts/gait_roughness.py [--amplitudes 0 0.5 1 1.5 2]
    [--preset non-smooth-hard] [--flat-start 0.03] [--seeds 10] [--nthread 0]
"""

import argparse

import numpy as np

from khr3hv import episode, terrains
from khr3hv.mcu import ADCConfig


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--amplitudes", type=float, nargs="+", default=[0, 0.5, 1, 1.5, 2])
    ap.add_argument(
        "--preset",
        default="non-smooth-hard",
        choices=["non-smooth-hard", "non-smooth-soft"],
    )
    ap.add_argument("--flat-start", type=float, default=0.03, help="[m]")
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--duration", type=float, default=10.0, help="[s]")
    ap.add_argument("--nthread", type=int, default=0)
    a = ap.parse_args()
    base = terrains.get(a.preset)
    print(
        f"{a.preset} height field, flat start {a.flat_start} m, "
        f"l = {base.correlation_length} m, {a.duration:g} s, seeds 0..{a.seeds - 1}"
    )
    print("| RMS height mm | controller | falls | steps (mean) | distance m (median) |")
    print("|---|---|---|---|---|")
    for amp in a.amplitudes:
        ground = terrains.replace(base, amplitude=amp * 1e-3, flat_start=a.flat_start)
        for ctl in ("open-loop", "table2"):
            cfg = episode.EpisodeConfig(
                terrain=ground,
                controller=ctl,
                adc=ADCConfig(noise=0.005),
                duration=a.duration,
            )
            m = episode.run(cfg, seeds=range(a.seeds), nthread=a.nthread).metrics
            print(
                f"| {amp:g} | {ctl} | {int(m['fell'].sum())}/{a.seeds} | "
                f"{m['steps'].mean():.1f} | {np.median(m['distance_m']):.3f} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
