"""The posture's kinematics: the seven posture numbers (controllers._gait)
to servo targets by sagittal leg IK, and the robot's centre of mass in a
sole's frame from the model, which sets the upper body's lean."""

from __future__ import annotations

import functools

import numpy as np

from khr3hv import robot

ROLL, LEAN, XL, XR, HL, HR, CROUCH = range(7)
NPARAM = 7
POSTURE_COLUMNS = {
    "roll": ROLL,
    "lean": LEAN,
    "x_left": XL,
    "x_right": XR,
    "lift_left": HL,
    "lift_right": HR,
    "crouch": CROUCH,
}

THIGH = 0.065  # [m] hip pitch to knee (model README)
SHANK = 0.065  # [m] knee to ankle pitch
HIP_ROLL_Y = 0.017  # [m] hip roll axis from the mid-plane (model)
ANKLE_ROLL_MAX = 0.166  # [rad] left ankle roll upper limit (mirrored right)
LEAN_MAX = 0.24  # [rad] the left hip roll's lower limit is -0.2409
_JOINT = {n: i for i, n in enumerate(robot.ACTUATOR_NAMES)}


def leg_ik(x: np.ndarray, h: np.ndarray, bend: float):
    """Hip pitch, knee, ankle pitch [rad] that put a flat foot x [m] ahead of
    and h [m] above its stable-pose position relative to the hip."""
    z0 = (THIGH + SHANK) * np.cos(bend)
    z = z0 - h  # hip-to-ankle drop, > 0
    d = np.minimum(np.hypot(x, z), 0.995 * (THIGH + SHANK))
    knee = 2 * np.arccos(d / (THIGH + SHANK))  # equal thigh and shank
    hip = np.arctan2(-x, z) - knee / 2
    return hip, knee, -(hip + knee)


def targets(params: np.ndarray, bend: float, crouch: float = 0.0) -> np.ndarray:
    """Servo targets (nsim, nu) in actuator order from posture params; the
    CROUCH column (0..1) blends the knee half-bend from the stable pose's to
    `bend` [rad] and lowers the hip by that fraction of `crouch` [m]. Both
    legs at once: (nsim, 2) arrays, left then right."""
    out = np.zeros((params.shape[0], len(robot.ACTUATOR_NAMES)))
    c = params[:, CROUCH]
    bend = robot.STABLE_BEND + (bend - robot.STABLE_BEND) * c
    roll, lean = params[:, ROLL], params[:, LEAN]
    h = foot_heights(params) + (crouch * c)[:, None]
    hip, knee, ankle = leg_ik(np.take(params, _X, axis=1), h, bend[:, None])
    out[:, _HIP_PITCH], out[:, _KNEE], out[:, _ANKLE_PITCH] = hip, knee, ankle
    out[:, _HIP_ROLL] = (lean - roll)[:, None]
    out[:, _ANKLE_ROLL] = roll[:, None]
    return out


# each leg's posture columns and joints' actuator indices, left then right
_X, _H = [XL, XR], [HL, HR]
_HIP_PITCH, _KNEE, _ANKLE_PITCH, _HIP_ROLL, _ANKLE_ROLL = (
    [_JOINT[f"{side}_{j}"] for side in robot.SIDES]
    for j in ("hip_pitch", "knee", "ankle_pitch", "hip_roll", "ankle_roll")
)
# the sign of the lean that raises each leg's hip (lean > 0 raises the right)
_RAISED_BY = np.array([-1.0, 1.0])


def foot_heights(params: np.ndarray) -> np.ndarray:
    """(nsim, 2) each foot's lift [m] below its own hip, left then right:
    its column (HL, HR) less what the lean raises that hip (the lean turns
    the pelvis about the stance hip; lean > 0 is over the left foot and
    raises the right hip)."""
    lean = params[:, LEAN]
    raised = np.sign(lean)[:, None] == _RAISED_BY
    up = 2 * HIP_ROLL_Y * np.sin(np.abs(lean))
    return np.take(params, _H, axis=1) - np.where(raised, up[:, None], 0.0)


@functools.cache
def _com_model():
    import mujoco

    from khr3hv import scene  # the scene builder imports no controller

    m = scene.build_model()
    return m, mujoco.MjData(m)


def com_in_sole(params: np.ndarray, bend: float, side: str = "left") -> np.ndarray:
    """The robot's centre of mass [m] in `side`'s sole frame (origin on the
    ankle roll axis, x forward, y to the left) for one posture (NPARAM,),
    from the model's kinematics: where the weight is if that sole is flat."""
    import mujoco

    m, d = _com_model()
    d.qpos[:] = m.key("stable").qpos
    q = targets(np.asarray(params, float)[None], bend)[0]
    for i, n in enumerate(robot.ACTUATOR_NAMES):
        d.qpos[m.joint(n).qposadr[0]] = q[i]
    mujoco.mj_kinematics(m, d)
    mujoco.mj_comPos(m, d)
    sole = m.body(robot.SOLE_BODIES[side]).id
    rot = d.xmat[sole].reshape(3, 3)
    return rot.T @ (d.subtree_com[m.body(robot.TORSO_BODY).id] - d.xpos[sole])


def _single_support(lean: float, shift_roll: float, bend: float, lift: float):
    p = np.zeros(NPARAM)
    p[ROLL], p[LEAN], p[HR], p[CROUCH] = shift_roll, lean, lift, 1.0
    return com_in_sole(p, bend, "left")[1]


@functools.cache
def com_range(shift_roll: float, bend: float, lift: float) -> tuple[float, float]:
    """Lateral CoM [m] from the stance ankle roll axis over lean 0..LEAN_MAX
    with the other foot `lift` up."""
    return (
        _single_support(0.0, shift_roll, bend, lift),
        _single_support(LEAN_MAX, shift_roll, bend, lift),
    )


@functools.cache
def lean_for(com: float, shift_roll: float, bend: float, lift: float) -> float:
    """The least lean [rad] in [0, LEAN_MAX] that puts the CoM `com` [m]
    outboard of the stance ankle roll axis (bisection on the model's CoM)."""
    if _single_support(0.0, shift_roll, bend, lift) >= com:
        return 0.0
    lo, hi = 0.0, LEAN_MAX
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        if _single_support(mid, shift_roll, bend, lift) < com:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)
