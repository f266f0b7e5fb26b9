"""What the sole boxes' collisions with a height field cost while walking.

The table2 episodes (seeds 0..4, 10 s) on the rough presets, side by side:
the product, and the same scene with the two sole boxes kept off height
fields (only the sole's sphere points meet them; flat ground is unchanged).
Prints wall time, falls and distances per preset; the metrics are also
compared value for value.

    .venv/bin/python scripts/experiments/sole_box_on_height_fields.py [--repeats 2]
"""

import argparse
import time

import numpy as np

from khr3hv import episode, scene

SOLES = ("left_sole", "right_sole")
NOT_A_GROUND_BIT = 8  # contype no ground's conaffinity holds


def product(**kw):
    return scene.build_spec(**kw).compile()


def soles_off_height_fields(**kw):
    spec = scene.build_spec(**kw)
    for g in spec.geoms:
        if g.name in SOLES:
            g.contype = NOT_A_GROUND_BIT
    return spec.compile()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=2)
    args = ap.parse_args()
    real = scene.build_model
    print(
        "| preset | variant | wall s (each repeat) | falls | distance m (seeds 0..4) |"
    )
    print("|---|---|---|---|---|")
    try:
        for preset in ("non-smooth-hard", "non-smooth-soft", "rough-large"):
            got = {}
            for _ in range(args.repeats):
                for name, build in (
                    ("product", product),
                    ("soles off", soles_off_height_fields),
                ):
                    scene.build_model = build
                    t0 = time.perf_counter()
                    r = episode.run(
                        episode.EpisodeConfig(terrain=preset, duration=10.0),
                        seeds=list(range(5)),
                        nthread=2,
                    )
                    got.setdefault(name, []).append(
                        (time.perf_counter() - t0, r.metrics)
                    )
            for name, runs in got.items():
                m = runs[0][1]
                walls = " / ".join(f"{w:.1f}" for w, _ in runs)
                dist = ", ".join(f"{x:.3f}" for x in m["distance_m"])
                falls = int(m["fell"].sum())
                print(f"| {preset} | {name} | {walls} | {falls}/5 | {dist} |")
            a, b = got["product"][0][1], got["soles off"][0][1]
            same = all(np.array_equal(a[k], b[k], equal_nan=True) for k in a)
            print(f"| {preset} | metrics identical | {same} | | |")
    finally:
        scene.build_model = real


if __name__ == "__main__":
    main()
