"""open-loop vs table2 per preset (docs/gait.md): 5 seeds, 10 s, same gait
parameters; open-loop waits dwell_time instead of the sensor gate.

.venv/bin/python scripts/gait_compare.py [--seeds 5] [--nthread 0]
    [--presets non-smooth-hard non-smooth-soft] [--set table2.gate_from=0.7]
"""

import argparse

from khr3hv import episode
from khr3hv.mcu import ADCConfig

PRESETS = ("smooth-hard", "smooth-soft", "non-smooth-hard", "non-smooth-soft")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--nthread", type=int, default=0)
    ap.add_argument("--duration", type=float, default=10.0, help="[s]")
    ap.add_argument("--presets", nargs="+", default=PRESETS, choices=PRESETS)
    ap.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="CTL.FIELD=VALUE",
        help="override a controller config field (repeatable)",
    )
    a = ap.parse_args()
    over: dict[str, dict] = {"open-loop": {}, "table2": {}}
    for item in a.set:
        key, _, value = item.partition("=")
        ctl, _, fld = key.partition(".")
        if ctl not in over or not fld or not value:
            ap.error(f"--set {item!r}: expected open-loop|table2.FIELD=VALUE")
        over[ctl][fld] = int(value) if value.isdigit() else float(value)
    print(
        "| preset | controller | falls | steps (min/mean) "
        "| distance m (min/mean) | mean step s |"
    )
    print("|---|---|---|---|---|---|")
    for name in a.presets:
        for ctl in ("open-loop", "table2"):
            cfg = episode.EpisodeConfig(
                terrain=name,
                controller=ctl,
                adc=ADCConfig(noise=0.005),
                duration=a.duration,
                controller_config=over[ctl] or None,
            )
            s = episode.run(cfg, seeds=range(a.seeds), nthread=a.nthread).summary()
            print(
                f"| {name} | {ctl} | {s['falls']}/{s['episodes']} | "
                f"{s['steps_min']} / {s['steps_mean']:.1f} | "
                f"{s['distance_min_m']:.3f} / {s['distance_mean_m']:.3f} | "
                f"{s['mean_step_s']:.2f} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
