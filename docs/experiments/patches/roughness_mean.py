"""gait_trials.py with the roughness estimate as a running mean of the
touchdown height changes (roughness_decay kept a step) instead of the
largest change, decaying: measured and not adopted
(docs/experiments/balance.md).

    .venv/bin/python docs/experiments/patches/roughness_mean.py table2 20 \\
        smooth-soft 0:40 '{"balance": "imu"}'
"""

import sys
from pathlib import Path

import numpy as np
from khr3hv.controllers import Balance

sys.path.insert(0, str(Path(__file__).parents[3] / "scripts" / "experiments"))
import gait_trials  # noqa: E402


def touchdown(self, ids, height):
    d = np.abs(height - self.touch_height[ids])
    seen = np.isfinite(d)
    k = self.config.roughness_decay
    mean = k * self.roughness[ids] + (1 - k) * np.where(seen, d, 0.0)
    self.roughness[ids] = np.where(seen, mean, self.roughness[ids])
    self.touch_height[ids] = height


if __name__ == "__main__":
    Balance.touchdown = touchdown
    gait_trials.main()
