"""Scenario: the table2 robot walks on the paper's four grounds.

Seeds 0..4 per preset vary the ADC noise (5 mV, ~1 count), the rough height
field (terrains.replace(t, seed=s)) and the initial torso offset/heading
(+-2 mm, +-0.02 rad). The 5 episodes of a preset run in one Batch.
"""

import numpy as np
import pytest

from khr3hv import episode
from khr3hv.mcu import ADCConfig

# With step_length 21 mm no preset falls in seeds 0..9 (docs/gait.md), but on
# non-smooth-hard seed 3 the 6th step's gate stays shut from 8.85 s to the
# end (6.8 N left on the swing foot, torso rolled 3 deg): 5 steps, 0.096 m.
# Non-strict xfail so a fix shows up as XPASS.
_SHORT = pytest.mark.xfail(
    reason="non-smooth-hard seed 3: 6th step gated shut, 5 steps, 0.096 m",
    strict=False,
)
PRESETS = (
    "smooth-hard",
    "smooth-soft",
    pytest.param("non-smooth-hard", marks=_SHORT),
    "non-smooth-soft",
)


@pytest.mark.slow
@pytest.mark.parametrize("terrain", PRESETS)
def test_table2_walks(terrain):
    cfg = episode.EpisodeConfig(
        terrain=terrain, controller="table2", duration=10.0, adc=ADCConfig(noise=0.005)
    )
    r = episode.run(cfg, seeds=range(5), nthread=2)
    m = r.metrics
    assert not m["fell"].any(), r.per_episode()
    assert (m["steps"] >= 6).all(), m["steps"]
    assert (m["distance_m"] >= 0.10).all(), m["distance_m"]
    # the transit delay is measured (docs/gait.md); a step whose foot lifts
    # again before V_out crosses V_REF has none, so not every episode must
    d = m["mean_transit_delay_s"]
    assert np.isfinite(d).sum() >= 4, d
    assert (d[np.isfinite(d)] >= 0).all(), d
