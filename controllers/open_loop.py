"""`open-loop`: Table II's primitives triggered by a clock, not the sensors:
the baseline the paper argues against. The lift follows the weight shift
after a fixed dwell, whatever the feet read."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from khr3hv.fields import Limit, field

from ._base import register
from ._gait import GaitConfig, Sequencer


@dataclass(kw_only=True, frozen=True)
class OpenLoopConfig(GaitConfig):
    """GaitConfig plus dwell_time [s]: the wait after the shift, chosen as
    about what the sensor gate takes on hard ground. No threshold: its
    transit delay is measured against table2's default V_REF
    (khr3hv.episode.metric_v_ref)."""

    dwell_time: float = field(
        0.1, Limit(float, 0.0, None, unit="s", help="wait after the shift, then lift")
    )


@register("open-loop", OpenLoopConfig)
class OpenLoop(Sequencer):
    """Batch clock-driven gait: step(v_adc, t) ignores v_adc."""

    def gate(self, v_adc: np.ndarray, t: float) -> np.ndarray:
        return (t - self.t0) >= self.config.dwell_time - 1e-9
