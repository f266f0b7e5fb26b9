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

from khr3hv.fields import Limit, field

from ._base import register
from ._gait import LEFT, SHIFT, WAITING, GaitConfig, Sequencer, phase_table

_ARMED = phase_table(SHIFT, *WAITING)  # the phases whose samples count


@dataclass(kw_only=True, frozen=True)
class Table2Config(GaitConfig):
    """GaitConfig plus the threshold and the touchdown sensing. v_ref [V]:
    between the double-support readout (~0.60 V, 6.7 N per foot) and the
    single-support one (~0.84 V, 13.4 N): 0.75 V is 11.3 N, 84 % of the
    weight on the stance foot."""

    v_ref: float = field(
        0.75,
        Limit(
            float,
            0.0,
            5.0,
            lo_open=True,
            hi_open=True,
            unit="V",
            help="stance foot reading that opens the gate",
        ),
    )
    # the gate is read from this fraction of shift_time on (1: only after
    # the shift); an open gate lifts the leg while the shift finishes, so a
    # ground that takes the weight quickly walks faster
    gate_from: float = field(
        0.7,
        Limit(
            float, 0.0, 1.0, help="fraction of the shift from which the gate is read"
        ),
    )
    # consecutive samples above v_ref that open the gate: a landing or
    # contact spike of a few ms must not lift the leg
    gate_samples: int = field(
        3, Limit(int, 1, 100, help="consecutive samples above v_ref that open the gate")
    )
    # touchdown: the swing foot's sample this far above its unloaded level
    touch_margin: float = field(
        0.03,
        Limit(
            float,
            0.0,
            1.0,
            lo_open=True,
            hi_open=True,
            unit="V",
            help="swing foot above its unloaded level: touchdown",
        ),
    )
    probe_depth: float = field(
        0.01,
        Limit(
            float, 0.0, 0.03, unit="m", help="lowest probe target below the stance foot"
        ),
    )
    probe_speed: float = field(
        0.03,
        Limit(
            float, 0.0, None, lo_open=True, unit="m/s", help="probe's lowering speed"
        ),
    )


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
