"""`table2`: the paper's threshold gait (its Table II).

    start in the stable position
    for i in 1..N: if V_L > V_REF move the right leg; if V_R > V_REF move the
    left leg
    return to the stable position

The weight shift onto the stance foot is commanded; the lift of the other
leg waits until the stance foot's sampled voltage exceeds V_REF, i.e. until
the swing foot is (nearly) unloaded, however long the ground takes. The
swing foot goes down until its own voltage reports contact; only then does
the next shift begin.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._base import register
from ._gait import LEFT, SHIFT, WAITING, GaitConfig, Sequencer, phase_table

_ARMED = phase_table(SHIFT, *WAITING)  # the phases whose samples count


@dataclass(kw_only=True, frozen=True)
class Table2Config(GaitConfig):
    """GaitConfig plus the threshold and the touchdown sensing. v_ref [V]:
    between the double-support readout (~0.60 V, 6.7 N per foot) and the
    single-support one (~0.84 V, 13.4 N): 0.75 V is 11.3 N, 84 % of the
    weight on the stance foot."""

    v_ref: float = 0.75
    # the gate is read from this fraction of shift_time on (1: only after
    # the shift); an open gate lifts the leg while the shift finishes, so a
    # ground that takes the weight quickly walks faster
    gate_from: float = 0.7
    # consecutive samples above v_ref that open the gate: a landing or
    # contact spike of a few ms must not lift the leg
    gate_samples: int = 3
    # touchdown: the swing foot's sample this far above its unloaded level
    touch_margin: float = 0.03  # [V]
    probe_depth: float = 0.01  # [m] lowest probe target below the stance foot
    probe_speed: float = 0.03  # [m/s]

    def __post_init__(self) -> None:
        # first: the generic check below would call it a number >= 0
        v = self.v_ref
        if isinstance(v, bool) or not (isinstance(v, int | float) and 0 < v < 5):
            raise ValueError(f"v_ref = {v!r}: must be in (0, 5) V")
        super().__post_init__()
        if not (isinstance(self.gate_samples, int) and 1 <= self.gate_samples <= 100):
            raise ValueError(
                f"gate_samples = {self.gate_samples!r}: must be an integer in [1, 100]"
            )
        if not 0 <= self.gate_from <= 1:
            raise ValueError(f"gate_from = {self.gate_from!r}: must be in [0, 1]")
        if not 0 < self.touch_margin < 1:
            raise ValueError(
                f"touch_margin = {self.touch_margin!r}: must be in (0, 1) V"
            )
        if self.probe_depth > 0.03:
            raise ValueError(
                f"probe_depth = {self.probe_depth!r}: must be in [0, 0.03] m"
            )
        if self.probe_speed <= 0:
            raise ValueError(f"probe_speed = {self.probe_speed!r}: must be > 0")


@register("table2", Table2Config)
class Table2(Sequencer):
    """Batch Table II controller: step(v_adc (nsim, 2) [V], t [s]) -> targets."""

    sensed = True

    @property
    def gate_from(self) -> float:
        return self.config.gate_from

    def touched(self, v_swing: np.ndarray, base: np.ndarray) -> np.ndarray:
        return v_swing > base + self.config.touch_margin

    def reset(self) -> np.ndarray:
        self.above = np.zeros(self.nsim, dtype=np.int64)
        return super().reset()

    def gate(self, v_adc: np.ndarray, t: float) -> np.ndarray:
        # stance left: V_L > V_REF moves the right leg; stance right: V_R
        v_stance = np.where(self.stance == LEFT, v_adc[:, 0], v_adc[:, 1])
        armed = _ARMED[self.phase]
        self.above = np.where(armed & (v_stance > self.config.v_ref), self.above + 1, 0)
        return self.above >= self.config.gate_samples
