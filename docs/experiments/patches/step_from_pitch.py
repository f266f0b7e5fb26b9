"""gait_trials.py with each swing's step lengthened by KHR_STEP_PITCH [m/rad]
x the tilt filter's pitch at the swing's start: measured and not adopted
(docs/experiments/balance.md).

    KHR_STEP_PITCH=0.15 .venv/bin/python docs/experiments/patches/step_from_pitch.py \\
        table2 20 non-smooth-hard 0:20 '{"balance": "imu"}' \\
        '{"amplitude": 0.004, "height_range": 0.024}'
"""

import os
import sys
from pathlib import Path

from khr3hv.controllers import Balance

sys.path.insert(0, str(Path(__file__).parents[3] / "scripts" / "experiments"))
import gait_trials  # noqa: E402

K = float(os.environ.get("KHR_STEP_PITCH", "0"))
adapted = Balance.step_length


def step_length(self):
    return adapted(self) + K * self.filter.tilt[:, 1]


if __name__ == "__main__":
    Balance.step_length = step_length
    gait_trials.main()
