"""How much a last-bit difference in the controller's arithmetic changes an
episode: the question behind moving the gait into C (a MuJoCo plugin) while
keeping every episode's metrics identical.

1. numpy's float64 functions against the C library's (Python's math), on
   this CPU: how many of 100,000 arguments differ.
2. The tilt filter's state moved by one ulp each tick (what a C library's
   tan or arctan2 would do in some ticks): `table2` + imu, seeds 0..4,
   10 s, distance walked with and without.

    .venv/bin/python scripts/experiments/last_bit.py
"""

import math

import numpy as np
from gait_trials import trial  # this folder's: the same episodes
from khr3hv.controllers import TiltFilter

from khr3hv import episode

N = 100_000


def functions() -> None:
    rng = np.random.default_rng(0)
    x = rng.uniform(-3.2, 3.2, N)
    y = rng.uniform(-1.0, 1.0, N)
    c = x / 3.3
    pairs = {
        "sin": (np.sin(x), [math.sin(u) for u in x]),
        "cos": (np.cos(x), [math.cos(u) for u in x]),
        "tan": (np.tan(x), [math.tan(u) for u in x]),
        "exp": (np.exp(x), [math.exp(u) for u in x]),
        "arccos": (np.arccos(c), [math.acos(u) for u in c]),
        "arctan2": (
            np.arctan2(x, y),
            [math.atan2(u, v) for u, v in zip(x, y, strict=True)],
        ),
        "hypot": (
            np.hypot(x, y),
            [math.hypot(u, v) for u, v in zip(x, y, strict=True)],
        ),
    }
    for name, (a, b) in pairs.items():
        n = int((a != np.array(b)).sum())
        print(f"numpy {name:8s} differs from libm in {n} of {N}")


def walked(preset: str) -> np.ndarray:
    cfg = trial(preset, "table2", 10.0, {"balance": "imu"})
    return episode.run(cfg, seeds=range(5), nthread=2).metrics["distance_m"]


def one_ulp() -> None:
    update = TiltFilter.update

    def nudged(self, imu, t):
        out = update(self, imu, t)
        self.angle = np.nextafter(self.angle, np.inf)
        return out

    for preset in ("smooth-hard", "non-smooth-hard"):
        a = walked(preset)
        TiltFilter.update = nudged
        try:
            b = walked(preset)
        finally:
            TiltFilter.update = update
        print(
            f"{preset}: distance [m] {np.round(a, 4).tolist()} -> "
            f"{np.round(b, 4).tolist()}; largest change {np.abs(a - b).max():.2e} m"
        )


if __name__ == "__main__":
    functions()
    one_ulp()
