"""Gait controllers: batch maps from sampled foot voltages to servo targets.

    ctl = khr3hv.controllers.make("table2", nsim=20, v_ref=0.75)
    ctrl = ctl.reset()                 # (nsim, nu) stable pose
    ctrl = ctl.step(v_adc, t)          # v_adc (nsim, 2) [V], left first
    ctrl = ctl.step(v_adc, t, imu)     # balance = "imu": imu (nsim, 6), khr3hv.imu

docs/gait.md describes the algorithm and its parameters.
"""

from ._balance import BALANCE_MODES, Balance, BalanceFields, TiltFilter, accel_tilt
from ._base import (
    Controller,
    broken,
    config_class,
    controller_class,
    forget_plugins,
    make,
    make_config,
    names,
    plugins,
    register,
    why_not,
)
from ._gait import LEFT, PHASES, RIGHT, GaitConfig, Sequencer
from ._kinematics import ANKLE_ROLL_MAX, NPARAM, POSTURE_COLUMNS, leg_ik, targets
from .open_loop import OpenLoop, OpenLoopConfig
from .table2 import Table2, Table2Config

__all__ = [
    "ANKLE_ROLL_MAX",
    "BALANCE_MODES",
    "Balance",
    "BalanceFields",
    "LEFT",
    "RIGHT",
    "TiltFilter",
    "accel_tilt",
    "NPARAM",
    "PHASES",
    "POSTURE_COLUMNS",
    "Controller",
    "GaitConfig",
    "OpenLoop",
    "OpenLoopConfig",
    "Sequencer",
    "Table2",
    "Table2Config",
    "broken",
    "config_class",
    "controller_class",
    "forget_plugins",
    "leg_ik",
    "make",
    "make_config",
    "names",
    "plugins",
    "register",
    "targets",
    "why_not",
]
