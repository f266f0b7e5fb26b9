"""The balance layer: the torso IMU's tilt and rate mixed into the leg servo
targets, as small humanoids mix their gyro (docs/gait.md). The pacing stays
the gait's: this layer only corrects the targets the gait computed.

Everything here runs on what the MCU read (khr3hv.imu): a complementary
filter makes the tilt from the gyro and the accelerometer, as a robot's own
board could. Its zero is the torso's attitude while the robot stands at the
start (calib_time), which also takes out the gyro's zero-rate error and the
accelerometer's zero-g error in the tilt.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from khr3hv import robot
from khr3hv.fields import Limit, check, field, out_of_range
from khr3hv.imu import NAXIS

BALANCE_MODES = ("none", "imu")
_JOINT = {n: i for i, n in enumerate(robot.ACTUATOR_NAMES)}


def _gain(hi: float, unit: str, help: str) -> Limit:
    """A value in [0, hi]."""
    return Limit(float, 0.0, hi, unit=unit, help=help)


def _positive(hi: float, unit: str, help: str) -> Limit:
    """A value in (0, hi]."""
    return Limit(float, 0.0, hi, lo_open=True, unit=unit, help=help)


@dataclass(kw_only=True, frozen=True)
class BalanceFields:
    """The balance layer's fields (SI), shared by every gait config.

    balance: "none" (the gait alone) or "imu". Each correction is
    gain x (tilt error) + rate gain x (tilt rate), on both legs, clipped to
    balance_limit: ankle pitch from the pitch, ankle roll and hip roll from
    the roll. The roll error is taken from the planned upper-body lean.
    """

    balance: str = field(
        "none",
        Limit(
            str, choices=BALANCE_MODES, help='"none": the gait alone; "imu": this layer'
        ),
    )
    # [rad/rad] ankle pitch and roll per rad of tilt: a tilt is undone at
    # the ankles, which set the leg's angle to the sole (one rad per rad
    # puts the leg back upright over a sole the bump rocked)
    ankle_tilt_gain: float = field(
        1.0, _gain(5.0, "rad/rad", "ankle pitch and roll per rad of tilt")
    )
    # [s] ankle per rad/s of tilt rate: the damping of the ankle strategy;
    # OP3's gyro gains are 0.045-0.10 s on ankle pitch, 0.05-0.11 s on roll
    ankle_rate_gain: float = field(
        0.08, _gain(1.0, "s", "ankle per rad/s of tilt rate")
    )
    # [rad/rad] and [s] on hip roll: the ankle's. In single support the
    # stance ankle roll sits at its joint limit (the weight shift uses its
    # whole range), so a roll towards the swing foot is the hip's alone;
    # OP3's half (0.5, 0.04 s) fell more (docs/experiments/balance.md)
    hip_tilt_gain: float = field(1.0, _gain(5.0, "rad/rad", "hip roll per rad of roll"))
    hip_rate_gain: float = field(
        0.08, _gain(1.0, "s", "hip roll per rad/s of roll rate")
    )
    # [1/s] rad of ankle roll per rad s of roll error while the gait waits
    # for its gate (hip roll: half), leaking away over leak_time otherwise:
    # a swing foot propped on a bump holds the body a few degrees off
    # upright, short of the stance threshold; this moves it on until the
    # stance foot reads it (measured: 2.6 deg held for 11 s on
    # non-smooth-soft, seed 14)
    wait_integral_gain: float = field(
        1.0, _gain(10.0, "1/s", "ankle roll per rad s of roll error while waiting")
    )
    leak_time: float = field(
        0.3, _positive(10.0, "s", "the integral leaks away over this otherwise")
    )
    # [rad] at most this on any joint: a sensor fault or a fall cannot drive
    # the legs to their limits (a quarter of the ankle roll's 0.65 rad range)
    balance_limit: float = field(
        0.15, _positive(0.5, "rad", "most correction on any joint")
    )
    # [s] complementary filter: the gyro below this period, the
    # accelerometer (gravity) above. Longer than a step (0.9 s): at 0.5 s the
    # weight shift's lateral accelerations reached the tilt (errors of 4 deg)
    tilt_tau: float = field(
        1.0, _positive(10.0, "s", "tilt filter: gyro below, accelerometer above")
    )
    # [s] standing still at the start: the gyro's zero-rate output and the
    # tilt's zero are averaged over it (the settle phase)
    calib_time: float = field(
        0.2, _positive(5.0, "s", "standing still at the start: the zeros")
    )
    # The step adapts to the ground the feet meet (a sensed gait only): at
    # each touchdown the swing foot's height against the stance foot's,
    # from the commanded legs at the sensed touch, is compared with the
    # previous touchdown's; the roughness estimate is the largest such
    # change, decaying by roughness_decay a step. Each swing takes
    # calm_step_length [m] at calm_roughness [m] or less, rough_step_length
    # at rough_roughness or more, linear between. Measured (seeds 0..9, 20
    # s, scripts/experiments/touch_heights.py): the change has a median
    # absolute deviation of 0.02 mm on smooth-hard, 1.1 mm on smooth-soft
    # (the touch is known to one tick's travel, 1-1.7 mm) and 3.4-4.0 mm
    # on the non-smooth presets; its largest is 3.2-3.5 mm on the smooth
    # ones and 22-26 mm on the non-smooth ones. With the layer a fixed
    # 55 mm step walks smooth ground at 0.054-0.056 m/s (seeds 0..4; the
    # adapted step 0.047-0.055 over seeds 0..39, its first steps careful
    # and a few smooth-soft ones read as rough) and 30 mm steps fell in
    # 0/20 on non-smooth-hard where 40 mm fell in 1/20.
    calm_step_length: float = field(
        0.055, _gain(0.06, "m", "step at calm_roughness or less")
    )
    rough_step_length: float = field(
        0.03, _gain(0.06, "m", "step at rough_roughness or more")
    )
    # calm_roughness < rough_roughness
    calm_roughness: float = field(0.002, _gain(0.05, "m", "roughness of calm ground"))
    rough_roughness: float = field(0.003, _gain(0.05, "m", "roughness of rough ground"))
    roughness_decay: float = field(
        0.8,
        Limit(float, 0.0, 1.0, hi_open=True, help="roughness estimate kept per step"),
    )
    # [m/s] a sensed gait whose gate is still shut after the wait's
    # unloading shortens the swing leg on at this speed, up to the lift's
    # top (UNLOAD): a swing foot propped on a bump held 3-4 N with the body
    # upright and the stance foot at 0.69-0.72 V for 12-16 s (measured,
    # non-smooth-hard seeds 13 and 39)
    unload_speed: float = field(
        0.01, _positive(0.1, "m/s", "swing leg shortening after the wait, gate shut")
    )
    # [rad] and [m] (a sensed gait only) while the gait waits for its gate
    # and the body is rolled more than push_roll towards the swing foot,
    # the swing leg lengthens at unload_speed, up to push_length, until the
    # wait ends: the unloading shortens a leg that may still be loaded,
    # and where a bump props that foot the body rolls onto it (measured:
    # 9.5 deg and both feet under V_REF for 11 s, non-smooth-soft seed 7);
    # the push rolls it back over the stance foot. 0.03 rad moved the slow
    # episode to another seed (docs/experiments/balance.md)
    push_roll: float = field(
        0.05, _positive(0.5, "rad", "roll towards the swing foot that starts the push")
    )
    push_length: float = field(
        0.01, _gain(0.03, "m", "most swing leg lengthening while waiting")
    )

    def __post_init__(self) -> None:
        self.check_balance()

    def check_balance(self) -> None:
        """Check every declared field (a gait config's too) and the
        roughness pair."""
        check(self)
        if not self.calm_roughness < self.rough_roughness:
            raise out_of_range(
                "calm_roughness",
                self.calm_roughness,
                f"< rough_roughness = {self.rough_roughness!r}",
            )


def accel_tilt(accel: np.ndarray) -> np.ndarray:
    """(nsim, 2) roll, pitch [rad] of the sensor from its specific force
    (nsim, 3) [m/s^2] at rest: gravity reads +g along the sensor's up axis.
    Roll about x (left side down is negative), pitch about y (nose down
    positive), as the ZYX angles of the sensor's attitude."""
    ax, ay, az = accel[:, 0], accel[:, 1], accel[:, 2]
    out = np.empty((len(accel), 2))
    out[:, 0], out[:, 1] = np.arctan2(ay, az), np.arctan2(-ax, np.hypot(ay, az))
    return out


class TiltFilter:
    """Batch complementary filter on the MCU's IMU samples (nsim, 6).

    update(imu, t) -> (tilt, rate): (nsim, 2) roll and pitch [rad] from the
    zero taken over calib_time, and their rates [rad/s] (gyro less its
    calibrated zero-rate output, turned into Euler-angle rates). Both are
    zero until the calibration ends.
    """

    def __init__(self, nsim: int, *, tau: float, calib_time: float):
        self.nsim, self.tau, self.calib_time = nsim, tau, calib_time
        self.reset()

    def reset(self) -> None:
        n = self.nsim
        self.t_prev: float | None = None
        self.dt = 0.0  # [s] the last update's interval
        self.t_start: float | None = None
        self.samples = 0
        self.gyro_sum = np.zeros((n, 3))
        self.tilt_sum = np.zeros((n, 2))
        self.gyro_zero = np.zeros((n, 3))
        self.tilt_zero = np.zeros((n, 2))
        self.ready = False
        self.angle = np.zeros((n, 2))  # roll, pitch estimate [rad]
        self.tilt = np.zeros((n, 2))
        self.rate = np.zeros((n, 2))

    def update(self, imu: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray]:
        imu = np.asarray(imu, float)
        if imu.shape != (self.nsim, NAXIS):
            raise ValueError(f"imu has shape {imu.shape}; expected ({self.nsim}, 6)")
        acc = accel_tilt(imu[:, 3:])
        if self.t_start is None:
            self.t_start = t
        if not self.ready:
            if t - self.t_start < self.calib_time - 1e-9 or self.samples == 0:
                self.samples += 1
                self.gyro_sum += imu[:, :3]
                self.tilt_sum += acc
                self.t_prev = t
                return self.tilt, self.rate
            self.gyro_zero = self.gyro_sum / self.samples
            self.angle = self.tilt_zero = self.tilt_sum / self.samples
            self.ready = True
        dt = self.dt = t - self.t_prev
        self.t_prev = t
        w = imu[:, :3] - self.gyro_zero
        roll, pitch = self.angle[:, 0], self.angle[:, 1]
        sr, cr = np.sin(roll), np.cos(roll)
        tp = np.tan(pitch)
        # body rates to ZYX Euler-angle rates
        self.rate = np.empty((self.nsim, 2))
        self.rate[:, 0] = w[:, 0] + (sr * w[:, 1] + cr * w[:, 2]) * tp
        self.rate[:, 1] = cr * w[:, 1] - sr * w[:, 2]
        alpha = self.tau / (self.tau + dt)
        self.angle = alpha * (self.angle + self.rate * dt) + (1 - alpha) * acc
        self.tilt = self.angle - self.tilt_zero
        return self.tilt, self.rate


class Balance:
    """Targets += the IMU correction, for a batch of nsim simulations.

    correct(ctrl, imu, t, lean, waiting) -> ctrl: ctrl (nsim, nu) [rad] the
    gait's targets, imu (nsim, 6) the MCU's samples, lean (nsim,) [rad] the
    gait's planned upper-body lean (hip rolls +lean: the torso rolls -lean),
    waiting (nsim,) bool: the gait waits for its gate (the roll error's
    integral grows only then).
    """

    # joints and the sign that opposes a positive tilt (measured on the
    # model: +0.05 rad on both ankle pitches pitches the torso back 0.049
    # rad; on both ankle rolls or hip rolls it rolls it by -0.036 / -0.032)
    PITCH = [_JOINT[f"{s}_ankle_pitch"] for s in robot.SIDES]
    ANKLE_ROLL = [_JOINT[f"{s}_ankle_roll"] for s in robot.SIDES]
    HIP_ROLL = [_JOINT[f"{s}_hip_roll"] for s in robot.SIDES]
    # the joints corrected and the term of u (pitch, ankle roll, hip roll) each takes
    _JOINTS = np.array(PITCH + ANKLE_ROLL + HIP_ROLL)
    _TERMS = np.repeat([0, 1, 2], len(robot.SIDES))

    def __init__(self, nsim: int, config: BalanceFields):
        self.nsim, self.config = nsim, config
        self.filter = TiltFilter(
            nsim, tau=config.tilt_tau, calib_time=config.calib_time
        )
        self.reset()

    def reset(self) -> None:
        self.filter.reset()
        self.correction = np.zeros((self.nsim, 3))  # ankle pitch, ankle roll, hip roll
        self.integral = np.zeros(self.nsim)  # [rad s] of roll error
        # [m] the ground's, as stepped on; unknown at the start: rough, so the
        # first steps are the careful ones
        self.roughness = np.full(self.nsim, self.config.rough_roughness)
        self.touch_height = np.full(self.nsim, np.nan)  # [m] the last touchdown's

    def touchdown(self, ids: np.ndarray, height: np.ndarray) -> None:
        """The swing feet of sims `ids` touched down `height` [m] above (+)
        their stance feet: update the roughness estimate."""
        d = np.abs(height - self.touch_height[ids])
        d = np.where(np.isfinite(d), d, 0.0)
        c = self.config
        self.roughness[ids] = np.maximum(d, c.roughness_decay * self.roughness[ids])
        self.touch_height[ids] = height

    def upright(self, limit: float) -> np.ndarray:
        """(nsim,) bool: both tilt estimates under `limit` [rad]."""
        return (np.abs(self.filter.tilt) < limit).all(1)

    def step_length(self) -> np.ndarray:
        """(nsim,) [m] the next swing's step, from the roughness estimate."""
        c = self.config
        w = (self.roughness - c.calm_roughness) / (c.rough_roughness - c.calm_roughness)
        w = np.clip(w, 0.0, 1.0)
        return c.calm_step_length + w * (c.rough_step_length - c.calm_step_length)

    def correct(
        self,
        ctrl: np.ndarray,
        imu: np.ndarray,
        t: float,
        lean: np.ndarray,
        waiting: np.ndarray | None = None,
    ) -> np.ndarray:
        c = self.config
        tilt, rate = self.filter.update(imu, t)
        if not self.filter.ready:
            return ctrl
        dt = self.filter.dt
        roll_err = tilt[:, 0] + lean
        pitch_err = tilt[:, 1]
        if waiting is None:
            waiting = np.zeros(self.nsim, bool)
        k_i = c.wait_integral_gain
        lim = c.balance_limit / max(k_i, 1e-12)  # no wind-up past the limit
        grown = np.minimum(np.maximum(self.integral + roll_err * dt, -lim), lim)
        self.integral = np.where(
            waiting, grown, self.integral * np.exp(-dt / c.leak_time)
        )
        u = np.empty((self.nsim, 3))
        u[:, 0] = c.ankle_tilt_gain * pitch_err + c.ankle_rate_gain * rate[:, 1]
        u[:, 1] = (
            c.ankle_tilt_gain * roll_err
            + c.ankle_rate_gain * rate[:, 0]
            + k_i * self.integral
        )
        u[:, 2] = (
            c.hip_tilt_gain * roll_err
            + c.hip_rate_gain * rate[:, 0]
            + 0.5 * k_i * self.integral
        )
        np.minimum(np.maximum(u, -c.balance_limit, out=u), c.balance_limit, out=u)
        self.correction = u
        out = ctrl.copy()
        out[:, self._JOINTS] += u[:, self._TERMS]  # each joint once
        return out

    def state(self) -> dict[str, np.ndarray]:
        f = self.filter
        return {
            "tilt_roll": f.tilt[:, 0].copy(),
            "tilt_pitch": f.tilt[:, 1].copy(),
            "balance_ankle_pitch": self.correction[:, 0].copy(),
            "balance_ankle_roll": self.correction[:, 1].copy(),
            "balance_hip_roll": self.correction[:, 2].copy(),
            "roughness": self.roughness.copy(),
        }
