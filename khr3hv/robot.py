"""KHR-3HV constants: names, keyframes, servo data and ICS position counts.

Everything here mirrors assets/mjcf/khr3hv/khr3hv.xml (tests keep the two in
step; the servo gains and armature are read from it); the sources of the
numbers are in that folder's README.md.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import TYPE_CHECKING
from xml.etree import ElementTree

import numpy as np

from khr3hv.paths import ROBOT_DIR

if TYPE_CHECKING:  # MuJoCo is imported where a model is used: not for --help
    import mujoco

SIDES = ("left", "right")
ARM_JOINTS = ("shoulder_pitch", "shoulder_roll", "elbow")
LEG_JOINTS = ("hip_roll", "hip_pitch", "knee", "ankle_pitch", "ankle_roll")

# Model order (the kinematic tree): head, left arm, right arm, left leg, right leg.
JOINT_NAMES: tuple[str, ...] = (
    ("head_yaw",)
    + tuple(f"{s}_{j}" for s in SIDES for j in ARM_JOINTS)
    + tuple(f"{s}_{j}" for s in SIDES for j in LEG_JOINTS)
)
# One position actuator per joint, named as its joint.
ACTUATOR_NAMES = JOINT_NAMES
NJOINT = len(JOINT_NAMES)  # 17 servos
ROOT_JOINT = "root"
TORSO_BODY = "torso"
FOOT_BODIES = {s: f"{s}_foot" for s in SIDES}
# sole and pad: a child of the foot (a compliant ground springs it)
SOLE_BODIES = {s: f"{s}_sole" for s in SIDES}
SOLE_CENTER_SITES = {s: f"{s}_sole_center" for s in SIDES}
IMU_SITE = "imu"
# gyro [rad/s] and accelerometer [m/s^2] at IMU_SITE, in that order
IMU_SENSORS = ("torso_gyro", "torso_acc")


# Joint ranges [rad]: legs and head from Kondo sample motions, arms from the
# servo's 270 deg; roll ranges mirror left/right (same axis on both sides).
def _deg(lo: float, hi: float) -> tuple[float, float]:
    return (round(math.radians(lo), 6), round(math.radians(hi), 6))


JOINT_RANGES: dict[str, tuple[float, float]] = {
    "head_yaw": _deg(-67.5, 67.5),
    "left_shoulder_pitch": _deg(-135, 135),
    "left_shoulder_roll": _deg(-5, 135),
    "left_elbow": _deg(-135, 135),
    "right_shoulder_pitch": _deg(-135, 135),
    "right_shoulder_roll": _deg(-135, 5),
    "right_elbow": _deg(-135, 135),
    "left_hip_roll": _deg(-13.8, 29.7),
    "left_hip_pitch": _deg(-119, 107),
    "left_knee": _deg(0, 100.6),
    "left_ankle_pitch": _deg(-114.8, 97.9),
    "left_ankle_roll": _deg(-27.7, 9.5),
    "right_hip_roll": _deg(-29.7, 13.8),
    "right_hip_pitch": _deg(-119, 107),
    "right_knee": _deg(0, 100.6),
    "right_ankle_pitch": _deg(-114.8, 97.9),
    "right_ankle_roll": _deg(-9.5, 27.7),
}

# Mass [kg]: the 17-DOF source's link masses (README.md).
MASS = 1.371

# Keyframes of khr3hv.xml. "stable" is the paper's stable position.
KEYFRAMES = ("zero", "stable", "lean_left", "lean_right")
STABLE_BEND = 0.25  # hip pitch -b, knee 2b, ankle pitch -b [rad]
LEAN_ROLL = 0.14  # hip roll -r, ankle roll +r [rad]: CoM 14 mm inside one sole


def _pose(bend: float, roll: float) -> dict[str, float]:
    q = dict.fromkeys(JOINT_NAMES, 0.0)
    for s in SIDES:
        q[f"{s}_hip_pitch"] = -bend
        q[f"{s}_knee"] = 2 * bend
        q[f"{s}_ankle_pitch"] = -bend
        q[f"{s}_hip_roll"] = -roll
        q[f"{s}_ankle_roll"] = roll
    return q


# Servo targets that hold each keyframe (the keyframes' ctrl).
POSES: dict[str, dict[str, float]] = {
    "zero": _pose(0.0, 0.0),
    "stable": _pose(STABLE_BEND, 0.0),
    "lean_left": _pose(STABLE_BEND, LEAN_ROLL),
    "lean_right": _pose(STABLE_BEND, -LEAN_ROLL),
}
STABLE_CTRL = POSES["stable"]

# Heights [m] on a flat floor at z = 0, settled (the keyframes' qpos).
STANDING_HEIGHT = 0.29174  # torso origin in "stable"
ZERO_POSE_HEIGHT = 0.29584  # torso origin in "zero", legs straight
ROBOT_HEIGHT = 0.405  # top of the head in "zero" (about 0.40 m: docs/references.md)

# Feet: one sensor pad under each sole, or four (toe/heel x inner/outer).
FOOT_SIZE = (0.108, 0.072)  # sole length x width [m]
SOLE_THICKNESS = 0.0165  # [m] with the pad
SOLE_BELOW_ROLL = 0.0265  # [m] pad bottom below the ankle roll axis
SOLE_OUTBOARD = 0.026  # [m] sole centre outboard of the ankle roll axis
LEG_PITCH_Y = 0.0283  # [m] pitch chain (thigh, shank) from the mid-plane
ANKLE_ROLL_Y = 0.0168  # [m] ankle roll axis from the mid-plane
PAD_THICKNESS = 0.001  # [m]
QUAD_PAD_SIZE = (0.014, 0.014)  # [m]: an A201 is 14 mm wide
PAD_LAYOUTS = ("single", "quad")
QUAD_PADS = ("toe_inner", "toe_outer", "heel_inner", "heel_outer")
# Height fields: a box pad over many cells makes more than MuJoCo's 50
# contacts per geom pair, and the kept subset changes from step to step; the
# sole is sampled there by sphere points (docs/terrains.md).
SOLE_POINTS = (4, 3)  # fore-aft x lateral, over a single pad
QUAD_POINTS = (2, 2)  # per quad pad
SOLE_POINT_RADIUS = 0.002  # [m]
# Collision bits (contype/conaffinity): robot geoms 1; pads 4 (flat ground);
# sole points 2 (height fields only).
PAD_BIT, POINT_BIT = 4, 2


def sensor_names(pads: str = "single") -> tuple[str, ...]:
    """Names of the foot-pressure sensors for a pad layout, left foot first."""
    if pads == "single":
        return tuple(f"{s}_foot_pressure" for s in SIDES)
    if pads == "quad":
        return tuple(f"{s}_foot_pressure_{p}" for s in SIDES for p in QUAD_PADS)
    raise ValueError(f"pads is {pads!r}; allowed: {PAD_LAYOUTS}")


def pad_site(sensor: str) -> str:
    """The site a foot-pressure sensor sits on (left_foot_pressure_toe_inner ->
    left_foot_pad_toe_inner)."""
    return sensor.replace("_pressure", "_pad")


# KRS-2552RHV servo at 11.1 V.
STALL_TORQUE = 1.373  # [N m] (14.0 kgf cm): the actuator's force limit
MAX_SPEED = math.radians(60) / 0.14  # [rad/s] 0.14 s / 60 deg = 7.48
# Back-EMF as joint damping: a saturated servo reaches exactly MAX_SPEED.
BACK_EMF_DAMPING = round(STALL_TORQUE / MAX_SPEED, 5)  # [N m s/rad]


def _servo_defaults() -> tuple[dict[str, str], dict[str, str]]:
    """The <joint> and <position> defaults of khr3hv.xml's servo class."""
    root = ElementTree.parse(ROBOT_DIR / "khr3hv.xml").getroot()
    servo = root.find("default/default[@class='khr3hv']")
    return servo.find("joint").attrib, servo.find("position").attrib


# inferred, not in the datasheet: the model defines them, read once here
_JOINT_DEFAULT, _POSITION_DEFAULT = _servo_defaults()
ARMATURE = float(_JOINT_DEFAULT["armature"])  # [kg m^2] reflected rotor inertia
FRICTIONLOSS = float(_JOINT_DEFAULT["frictionloss"])  # [N m] gear friction
KP = float(_POSITION_DEFAULT["kp"])  # [N m/rad] position gain
# [N m s/rad] servo derivative gain, inside the torque clamp
KV = float(_POSITION_DEFAULT["kv"])
# Step-test margin over MAX_SPEED with no external load: joint coupling only.
SPEED_MARGIN = 0.01

# ICS position counts: 3500..11500 over 270 deg, 7500 at neutral (joint 0).
ICS_MIN = 3500
ICS_MAX = 11500
ICS_NEUTRAL = 7500
ICS_SPAN = math.radians(270)
ICS_PER_RAD = (ICS_MAX - ICS_MIN) / ICS_SPAN


def rad_to_ics(angle, sign: int = 1):
    """Joint angle [rad] to ICS position counts (rounded, clipped to the
    servo's range). `sign` is -1 for a servo mounted reversed."""
    counts = np.rint(ICS_NEUTRAL + sign * np.asarray(angle, float) * ICS_PER_RAD)
    counts = np.clip(counts, ICS_MIN, ICS_MAX).astype(int)
    return int(counts) if counts.ndim == 0 else counts


def ics_to_rad(counts, sign: int = 1):
    """ICS position counts to joint angle [rad]; counts outside 3500..11500
    are refused."""
    c = np.asarray(counts, float)
    if np.any((c < ICS_MIN) | (c > ICS_MAX)):
        raise ValueError(f"ICS counts {counts!r} outside [{ICS_MIN}, {ICS_MAX}]")
    angle = sign * (c - ICS_NEUTRAL) / ICS_PER_RAD
    return float(angle) if angle.ndim == 0 else angle


def ctrl_vector(pose: Mapping[str, float], model: mujoco.MjModel | None = None):
    """Servo targets in actuator order from a {joint: angle} mapping (missing
    joints at 0). With a model, its actuator order is used."""
    unknown = set(pose) - set(JOINT_NAMES)
    if unknown:
        raise ValueError(f"unknown joint(s) {sorted(unknown)}; allowed: {JOINT_NAMES}")
    names = (
        ACTUATOR_NAMES
        if model is None
        else tuple(model.actuator(i).name for i in range(model.nu))
    )
    return np.array([pose.get(n, 0.0) for n in names])


def reset(model: mujoco.MjModel, data: mujoco.MjData, keyframe: str = "stable"):
    """Reset data to a keyframe (qpos, ctrl, sensor plugin state) and run
    mj_forward."""
    import mujoco

    key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, keyframe)
    if key < 0:
        raise ValueError(f"no keyframe {keyframe!r}; allowed: {KEYFRAMES}")
    mujoco.mj_resetDataKeyframe(model, data, key)
    mujoco.mj_forward(model, data)
