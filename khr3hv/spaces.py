"""What the environments (khr3hv.envs) and their policies (khr3hv.policies)
share: the action spaces, the observation keys and EnvConfigError."""

from __future__ import annotations

import numpy as np

from khr3hv import controllers, robot

ACTION_SPACES = ("servo", "primitive")
OBSERVATIONS = ("foot_adc", "foot_volts", "imu", "joint_pos", "joint_vel", "ctrl")

# Reduced action space: the posture parameters of Table II's leg-motion
# primitive (controllers._gait): weight-shift roll [rad], each foot's x
# relative to its hip [m], each foot's lift [m].
PRIMITIVE_NAMES = ("roll", "x_left", "x_right", "lift_left", "lift_right")
PRIMITIVE_MIN = np.array([-controllers.ANKLE_ROLL_MAX, -0.05, -0.05, 0.0, 0.0])
PRIMITIVE_MAX = np.array([controllers.ANKLE_ROLL_MAX, 0.05, 0.05, 0.04, 0.04])

# their columns in the controllers' posture params
PRIMITIVE_COLUMNS = [controllers.POSTURE_COLUMNS[n] for n in PRIMITIVE_NAMES]


def primitive_targets(action: np.ndarray) -> np.ndarray:
    """Servo targets (17,) [rad] from the 5 posture parameters
    (PRIMITIVE_NAMES), by the controllers' leg IK at the stable bend."""
    params = np.zeros((1, controllers.NPARAM))
    params[0, PRIMITIVE_COLUMNS] = action
    return controllers.targets(params, robot.STABLE_BEND)[0]


class EnvConfigError(ValueError):
    """A bad argument to load(): unknown environment, terrain or override,
    or an override out of its range."""


__all__ = [
    "ACTION_SPACES",
    "OBSERVATIONS",
    "PRIMITIVE_COLUMNS",
    "PRIMITIVE_MAX",
    "PRIMITIVE_MIN",
    "PRIMITIVE_NAMES",
    "EnvConfigError",
    "primitive_targets",
]
