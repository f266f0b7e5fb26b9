"""`reflex`: a sensor-paced gait that is not Table II, and `ridges`, a
ground of parallel ridges, as another package would add them to khr3hv.

- The gate is differential: the swing leg lifts once the stance foot reads
  `v_margin` more than the swing foot for `gate_samples` samples, whatever
  either reads alone, so a sensor whose offset or gain drifted paces the
  same step (Table II compares the stance foot with a fixed V_REF).
- A landing reflex: when a foot's voltage jumps by more than `jump` in one
  control period (an impact, or the body rocking onto that foot), that leg
  shortens by `reflex_depth` and lengthens back over `reflex_time`, as a
  knee gives under a sudden load.

Everything else is khr3hv's gait primitive (khr3hv.controllers.Sequencer):
the weight shift, lift, swing and the sensed touchdown.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from khr3hv.controllers import GaitConfig, Sequencer

from khr3hv import controllers, terrains
from khr3hv.fields import out_of_range

LIFT = (
    controllers.POSTURE_COLUMNS["lift_left"],
    controllers.POSTURE_COLUMNS["lift_right"],
)


@dataclass(kw_only=True, frozen=True)
class ReflexConfig(GaitConfig):
    """GaitConfig plus the differential gate and the reflex (SI)."""

    v_margin: float = 0.2  # [V] stance minus swing foot that opens the gate
    gate_samples: int = 3
    gate_from: float = 0.7  # of the shift, as table2
    touch_margin: float = 0.03  # [V] swing foot above its level in the air
    probe_depth: float = 0.01  # [m] a sensed gait's probe (Sequencer)
    probe_speed: float = 0.03  # [m/s]
    jump: float = 0.15  # [V] in one control period: the reflex
    reflex_depth: float = 0.004  # [m]
    reflex_time: float = 0.15  # [s]

    def __post_init__(self) -> None:
        super().__post_init__()
        if not 0 < self.v_margin < 5:
            raise out_of_range("v_margin", self.v_margin, "in (0, 5) V")
        if not (isinstance(self.gate_samples, int) and 1 <= self.gate_samples <= 100):
            words = "an integer in [1, 100]"
            raise out_of_range("gate_samples", self.gate_samples, words)
        if not 0 < self.jump < 5:
            raise out_of_range("jump", self.jump, "in (0, 5) V")
        if not 0 <= self.reflex_depth <= 0.01:
            raise out_of_range("reflex_depth", self.reflex_depth, "in [0, 0.01] m")


@controllers.register("reflex", ReflexConfig)
class Reflex(Sequencer):
    """step(v_adc (nsim, 2) [V], t [s], imu) -> targets (nsim, nu) [rad]."""

    sensed = True

    @property
    def gate_from(self) -> float:
        return self.config.gate_from

    def reset(self) -> np.ndarray:
        self.above = np.zeros(self.nsim, dtype=np.int64)
        self.v_prev = None
        self.reflex_t = np.full((self.nsim, 2), -np.inf)  # last jump per foot [s]
        self.give = np.zeros((self.nsim, 2))  # [m] each leg's reflex now
        return super().reset()

    def gate(self, v_adc: np.ndarray, t: float) -> np.ndarray:
        left = self.stance == controllers.LEFT
        v_st = np.where(left, v_adc[:, 0], v_adc[:, 1])
        v_sw = np.where(left, v_adc[:, 1], v_adc[:, 0])
        ok = v_st - v_sw > self.config.v_margin
        self.above = np.where(ok, self.above + 1, 0)
        return self.above >= self.config.gate_samples

    def touched(self, v_swing: np.ndarray, base: np.ndarray) -> np.ndarray:
        return v_swing > base + self.config.touch_margin

    def step(self, v_adc, t, imu=None):
        ctrl = super().step(v_adc, t, imu)
        v = np.asarray(v_adc, float)
        if self.v_prev is not None:
            jumped = v - self.v_prev > self.config.jump
            self.reflex_t[jumped] = t
        self.v_prev = v.copy()
        # the reflex: each leg shortened by reflex_depth, easing back linearly
        age = (t - self.reflex_t) / self.config.reflex_time
        give = self.give = self.config.reflex_depth * np.clip(1 - age, 0, 1)
        if give.any():
            bend, crouch = self.config.bend, self.config.crouch
            shorter = self.params.copy()
            shorter[:, LIFT] += give
            ctrl = ctrl + (
                controllers.targets(shorter, bend, crouch)
                - controllers.targets(self.params, bend, crouch)
            )
        return ctrl

    def state(self) -> dict[str, np.ndarray]:
        out = super().state()  # logged to Rerun as controller/<name>
        out["reflex_left"], out["reflex_right"] = self.give[:, 0], self.give[:, 1]
        return out


@terrains.register("ridges")
@dataclass(kw_only=True)
class Ridges(terrains.Terrain):
    """Flat ground with `count` ridges across the path from `start_x` [m]:
    `height` [m] high, `width` [m] wide, one every `pitch` [m]."""

    height: float = 0.004
    width: float = 0.02
    pitch: float = 0.08
    count: int = 8
    start_x: float = 0.1

    def validate(self) -> None:
        if not 0 < self.height <= 0.05:
            raise out_of_range("Ridges.height", self.height, "in (0, 0.05] m")
        if not 0 < self.width < self.pitch <= 1:
            words = f"in (0, pitch) m with pitch = {self.pitch!r} <= 1 m"
            raise out_of_range("Ridges.width", self.width, words)
        if not (isinstance(self.count, int) and 1 <= self.count <= 200):
            raise out_of_range("Ridges.count", self.count, "an integer in [1, 200]")
        x0, x1 = (
            self.center[0] - self.extent[0] / 2,
            self.center[0] + self.extent[0] / 2,
        )
        if not x0 < self.start_x < self.start_x + self.count * self.pitch < x1:
            words = f"such that all ridges lie inside x in ({x0:g}, {x1:g}) m"
            raise out_of_range("Ridges.start_x", self.start_x, words)

    def boxes(self):
        out = super().boxes()
        half = np.array([self.width / 2, self.extent[1] / 2, self.height / 2])
        for i in range(self.count):
            x = self.start_x + i * self.pitch + self.width / 2
            out.append((np.array([x, self.center[1], self.height / 2]), half, 0.0))
        return out
