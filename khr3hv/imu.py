"""The torso IMU: an InvenSense MPU-6050 (3-axis gyroscope and 3-axis
accelerometer, 16-bit converters) that the MCU reads once per control
period, as it samples the foot voltages.

Defaults are the datasheet's (docs/references.md): gyroscope +-250 deg/s
(131 LSB per deg/s), accelerometer +-2 g (16384 LSB/g), noise from its
spectral densities over the 42/44 Hz low-pass setting, and per-episode
errors drawn uniformly within its tolerances: zero-rate output +-20 deg/s,
zero-g output +-50 mg, sensitivity +-3 %. Each simulation of a batch draws
its errors and noise from its own seed, so an episode does not depend on
the batch it runs in.

The part's digital low-pass (DLPF_CFG = 3: 42 Hz gyro, 44 Hz accelerometer,
about 5 ms delay) is modelled as the mean over the control period, which
has the same -3 dB point (44 Hz for 10 ms) and delay (half the period):
`period_means` computes it exactly from the torso's attitude and velocity
at two ticks. A point sample at 100 Hz would alias the sole's impact
vibrations into the tilt filter.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from khr3hv.fields import Limit, check, field
from khr3hv.mcu import NoiseStream, seed_list

G = 9.80665  # [m/s^2] standard gravity: the datasheet's g
NAXIS = 6  # gyro x, y, z [rad/s], then accelerometer x, y, z [m/s^2]


@dataclass(kw_only=True, frozen=True)
class IMUConfig:
    """gyro_range [rad/s], accel_range [m/s^2]: full scale, +-; bits: word
    length; gyro_noise [rad/s], accel_noise [m/s^2]: white noise std per
    sample; gyro_bias [rad/s], accel_bias [m/s^2]: zero-rate and zero-g
    errors, each axis uniform in +-this per episode; scale_error: gain
    error, each axis uniform in +-this per episode."""

    gyro_range: float = field(
        math.radians(250.0),  # FS_SEL = 0
        Limit(
            float, 0.0, 100.0, lo_open=True, unit="rad/s", help="gyro full scale, +-"
        ),
    )
    accel_range: float = field(
        2 * G,  # AFS_SEL = 0
        Limit(
            float, 0.0, 100 * G, lo_open=True, unit="m/s^2", help="accel full scale, +-"
        ),
    )
    bits: int = field(16, Limit(int, 8, 24, help="converter word length"))
    gyro_noise: float = field(
        # 0.005 deg/s/sqrt(Hz) over the 42 Hz gyro low-pass (DLPF_CFG = 3)
        math.radians(0.005 * math.sqrt(42.0)),
        Limit(float, 0.0, 1.0, unit="rad/s", help="gyro white noise std per sample"),
    )
    accel_noise: float = field(
        # 400 ug/sqrt(Hz) over the 44 Hz accelerometer low-pass
        400e-6 * G * math.sqrt(44.0),
        Limit(float, 0.0, 10.0, unit="m/s^2", help="accel white noise std per sample"),
    )
    gyro_bias: float = field(
        math.radians(20.0),  # initial ZRO tolerance
        Limit(float, 0.0, 1.0, unit="rad/s", help="zero-rate error, +- per episode"),
    )
    accel_bias: float = field(
        0.05 * G,  # zero-g tolerance, x and y (z: 80 mg)
        Limit(float, 0.0, 10.0, unit="m/s^2", help="zero-g error, +- per episode"),
    )
    scale_error: float = field(
        0.03,  # sensitivity tolerance, both parts
        Limit(float, 0.0, 0.5, help="gain error, +- per episode (fraction)"),
    )

    def __post_init__(self) -> None:
        check(self)

    def lsb(self) -> np.ndarray:
        """(6,) SI units per count: gyro axes, then accelerometer axes."""
        half = 1 << (self.bits - 1)
        return np.repeat([self.gyro_range / half, self.accel_range / half], 3)


# The Hamilton product conj(a) b of wxyz quaternions as four (n, 4) terms
# summed in order, term k = a_k * b[:, _QPERM[k]] * _QSIGN[k]: output i's
# terms are those of the textbook formula, in its order and with its signs
# (conj(a)'s included: x - y and x + (-y) round alike), in four array
# operations instead of forty.
_QPERM = np.array([[0, 1, 2, 3], [1, 0, 3, 2], [2, 3, 0, 1], [3, 2, 1, 0]])
_QSIGN = (
    np.array(
        [[1, 1, 1, 1], [-1, 1, -1, 1], [-1, 1, 1, -1], [-1, -1, 1, 1]], dtype=float
    )
    * np.array([1.0, -1.0, -1.0, -1.0])[:, None]
)
# the world-from-sensor matrix's transpose (world -> sensor) from the nine
# products p of a unit quaternion's components, row-major: entry e is
# r = 2 (p[_RA[e]] + _RSIGN[e] p[_RB[e]]) off the diagonal and 1 - r on it
# (_RDIAG)
_P1 = np.array([1, 2, 3, 1, 1, 2, 0, 0, 0])  # xx yy zz xy xz yz wx wy wz
_P2 = np.array([1, 2, 3, 2, 3, 3, 1, 2, 3])
_XX, _YY, _ZZ, _XY, _XZ, _YZ, _WX, _WY, _WZ = range(9)
_RA = np.array([_YY, _XY, _XZ, _XY, _XX, _YZ, _XZ, _YZ, _XX])
_RB = np.array([_ZZ, _WZ, _WY, _WZ, _ZZ, _WX, _WY, _WX, _YY])
_RSIGN = np.array([1, 1, -1, -1, 1, 1, 1, -1, 1], dtype=float)
_RDIAG = np.array([1, 0, 0, 0, 1, 0, 0, 0, 1], dtype=bool)
_GRAVITY = np.array([0.0, 0.0, G])


def period_means(
    quat0: np.ndarray,
    quat1: np.ndarray,
    vel0: np.ndarray,
    vel1: np.ndarray,
    period: float,
) -> tuple[np.ndarray, np.ndarray]:
    """The mean body rate (nsim, 3) [rad/s] and specific force (nsim, 3)
    [m/s^2] in the sensor frame over one period [s], from the sensor's world
    attitude (wxyz) and world velocity [m/s] at its start (0) and end (1):
    the rotation between the attitudes over the period, and the velocity
    change plus gravity turned into the frame at the period's end."""
    q0, q1 = np.asarray(quat0, float), np.asarray(quat1, float)
    # np.take keeps rows contiguous (fancy indexing on axis 1 would not), so
    # the reductions below add in the order they did
    t = q0[:, :, None] * np.take(q1, _QPERM, axis=1) * _QSIGN
    dq = t[:, 0] + t[:, 1] + t[:, 2] + t[:, 3]  # conj(q0) q1
    np.negative(dq, out=dq, where=dq[:, :1] < 0)  # the short way round
    v = dq[:, 1:]
    s = np.sqrt(np.add.reduce(v * v, axis=1, keepdims=True))  # its norm
    angle = 2 * np.arctan2(s, dq[:, :1])
    axis = np.divide(v, s, out=np.zeros_like(v), where=s > 1e-12)
    gyro = axis * angle / period
    f_world = (np.asarray(vel1, float) - vel0) / period + _GRAVITY
    p = np.take(q1, _P1, axis=1) * np.take(q1, _P2, axis=1)
    r = 2 * (np.take(p, _RA, axis=1) + np.take(p, _RB, axis=1) * _RSIGN)
    rot = np.where(_RDIAG, 1 - r, r).reshape(-1, 3, 3)
    return gyro, np.einsum("nij,nj->ni", rot, f_world)


class IMU:
    """The MPU-6050 of nsim simulations.

    read(gyro, accel) -> (counts, values): the true rates (nsim, 3) [rad/s]
    and specific forces (nsim, 3) [m/s^2] in the sensor frame, with this
    episode's gain and offset errors and a fresh noise draw, rounded to
    signed `bits`-bit counts (saturating at full scale); values = counts x
    lsb (nsim, 6), gyro first.
    """

    def __init__(
        self,
        config: IMUConfig | None = None,
        *,
        nsim: int = 1,
        seed: int | Sequence[int] = 0,
    ):
        self.config = config or IMUConfig()
        self.nsim = nsim
        self.seeds = seed_list(seed, nsim)
        self.lsb = self.config.lsb()
        self.reset()

    def reset(self) -> None:
        c = self.config
        # the IMU's own streams: the ADC's noise draws stay what they were
        rngs = [np.random.default_rng([s, 11]) for s in self.seeds]
        err = np.stack([r.uniform(-1, 1, (2, NAXIS)) for r in rngs])
        self.scale = 1 + c.scale_error * err[:, 0]
        self.bias = err[:, 1] * np.repeat([c.gyro_bias, c.accel_bias], 3)
        self.noise = np.repeat([c.gyro_noise, c.accel_noise], 3)
        half = 1 << (c.bits - 1)
        self._lo, self._hi = -half, half - 1
        self._noise = NoiseStream(rngs, NAXIS, self.noise)

    def read(
        self, gyro: np.ndarray, accel: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        x = np.concatenate([np.asarray(gyro, float), np.asarray(accel, float)], -1)
        if x.shape != (self.nsim, NAXIS):
            raise ValueError(
                f"gyro and accel have shapes {np.shape(gyro)} and "
                f"{np.shape(accel)}; expected ({self.nsim}, 3) each"
            )
        x = x * self.scale + self.bias + self._noise.draw()  # noise: scaled draws
        counts = np.rint(x / self.lsb)
        np.minimum(np.maximum(counts, self._lo, out=counts), self._hi, out=counts)
        counts = counts.astype(np.int64)
        return counts, counts * self.lsb
