"""The recording's timeline and entity paths (docs/cli.md), declared once:
the log writes them, the blueprint shows them and the reader reads them back.

    world/<body>                 Transform3D per tick; geoms below, static
    world/ground                 world-body geoms (rigid terrain), static
    world/pad_force              Arrows3D: pad normal force f_press per foot
    world/contacts               Arrows3D: each ground contact's force on the
                                 robot (normal and friction), per tick
    feet/<side>/{f_press,z,V_out,adc,foot_z}, feet/v_ref
    legs/x/<side>                foot x (the paper's Fig. 5)
    torso/pos, torso/zaxis       for the fall metric
    imu/gyro, imu/accel          the MCU's torso IMU samples [rad/s], [m/s^2]
    imu/tilt                     the balance layer's roll and pitch [rad]
    controller/{phase,stance,steps}, controller/events (TextLog)
    controller/<name>            every other number the controller's state()
                                 gives per simulation (the balance layer's
                                 corrections, a plugin's own state)
    episode/final_torso_pos      torso position after the last step
    scenario                     resolved scenario (JSON), static

`khr3hv record --rerun` streams a recording of its own on the timeline
LIVE_TIMELINE: analyzer/V_L, analyzer/V_R, the two channels' volts.
"""

from __future__ import annotations

from khr3hv import robot

TIMELINE = "sim_time"
SIDES = robot.SIDES  # feet/<side>, legs/x/<side>

WORLD = "world"
GROUND = "world/ground"
PAD_FORCE = "world/pad_force"
CONTACTS = "world/contacts"
# per-foot series: feet/<side>/<name>
FOOT_SERIES = ("f_press", "z", "V_out", "adc", "foot_z")
V_REF = "feet/v_ref"
LEGS_X = "legs/x"
TORSO_POS = "torso/pos"
TORSO_ZAXIS = "torso/zaxis"
# the controller state with panels of its own: controller/<name>
CONTROLLER_STATE = ("phase", "stance", "steps")
EVENTS = "controller/events"
FINAL_TORSO_POS = "episode/final_torso_pos"
SCENARIO = "scenario"
LIVE_TIMELINE = "time"
LIVE_VOLTS = ("analyzer/V_L", "analyzer/V_R")


def body(name: str) -> str:
    """A body's transform; its geoms are logged below it."""
    return f"{WORLD}/{name}"


def foot(side: str, series: str) -> str:
    return f"feet/{side}/{series}"


def leg_x(side: str) -> str:
    return f"{LEGS_X}/{side}"


def imu(series: str) -> str:
    return f"imu/{series}"


def controller(name: str) -> str:
    return f"controller/{name}"
