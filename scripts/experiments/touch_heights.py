"""The balance layer's roughness input: the change of the swing foot's
height against the stance foot's (from the commanded legs, at the sensed
touchdown) from one touchdown to the next, per preset. `table2` + imu,
20 s, 5 mV ADC noise. Prints the median absolute deviation, the 95th
percentile and the largest change [mm].

    .venv/bin/python scripts/experiments/touch_heights.py 0:10 \\
        smooth-hard smooth-soft non-smooth-hard non-smooth-soft
"""

import sys

import numpy as np
from gait_trials import trial  # this folder's: the same episodes
from khr3hv.controllers import Balance

from khr3hv import episode


def changes(preset: str, seeds: range) -> np.ndarray:
    """[m] every touchdown's height change, all episodes."""
    seen: list[tuple[int, float]] = []
    touchdown = Balance.touchdown

    def spy(self, ids, height):
        seen.extend(zip(ids.tolist(), height.tolist(), strict=True))
        return touchdown(self, ids, height)

    Balance.touchdown = spy
    try:
        cfg = trial(preset, "table2", 20.0, {"balance": "imu"})
        episode.run(cfg, seeds=seeds, nthread=2)
    finally:
        Balance.touchdown = touchdown
    per_sim: dict[int, list[float]] = {}
    for i, h in seen:
        per_sim.setdefault(i, []).append(h)
    return np.concatenate([np.diff(h) for h in per_sim.values()])


def main() -> None:
    seeds = range(*map(int, sys.argv[1].split(":")))
    for preset in sys.argv[2:]:
        d = changes(preset, seeds) * 1e3
        mad = np.median(np.abs(d - np.median(d)))
        print(
            f"{preset:16s} {len(d)} changes: MAD {mad:.3f} mm, "
            f"95th percentile of |change| {np.percentile(np.abs(d), 95):.2f} mm, "
            f"largest {np.abs(d).max():.2f} mm",
            flush=True,
        )


if __name__ == "__main__":
    main()
