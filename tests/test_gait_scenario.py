"""Scenario: the table2 robot walks on the paper's four grounds.

Seeds 0..4 per preset vary the ADC noise (5 mV, ~1 count), the rough height
field (terrains.replace(t, seed=s)) and the initial torso offset/heading
(+-2 mm, +-0.02 rad). The 5 episodes of a preset run in one Batch.
"""

import numpy as np
import pytest

from khr3hv import episode
from khr3hv.mcu import ADCConfig

# The rough presets are not met (docs/gait.md, known limits): with the
# defaults an episode on each rough preset stalls at 4 steps in seeds 0..4
# (a foot on a bump keeps part of the weight; Table II holds the stance).
# Non-strict xfail so a fix shows up as XPASS; the smooth presets are real
# checks.
_ROUGH = pytest.mark.xfail(
    reason="rough ground: stalls (< 6 steps or < 0.10 m) in some seeds (docs/gait.md)",
    strict=False,
)
PRESETS = (
    "smooth-hard",
    "smooth-soft",
    pytest.param("non-smooth-hard", marks=_ROUGH),
    pytest.param("non-smooth-soft", marks=_ROUGH),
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


@pytest.mark.slow
@pytest.mark.parametrize(
    "terrain", [p if isinstance(p, str) else p.values[0] for p in PRESETS]
)
def test_feet_never_touch(terrain):
    """20 s of table2 walking: the two feet (sole, pad and sole-point geoms)
    stay apart, in double support and while one swings past the other, for
    as long as the robot is up (non-smooth-hard seed 0 falls at 16.6 s; a
    falling robot may fold its legs), over every step taken."""
    import mujoco

    from khr3hv import robot

    closest = []  # (sim, t, distance)
    scratch = {}

    def check(tick):
        b = tick.batch
        for i in np.flatnonzero(tick.alive):
            m = b.get_model(i)
            if scratch.get("m") is not m:
                scratch.update(m=m, d=mujoco.MjData(m))
                geoms = [
                    [g for g in range(m.ngeom) if m.geom_bodyid[g] == m.body(s).id]
                    for s in robot.SOLE_BODIES.values()
                ]
                scratch["pairs"] = [(a, c) for a in geoms[0] for c in geoms[1]]
            d = b.get_data(i, scratch["d"])
            mujoco.mj_kinematics(m, d)
            fromto = np.zeros(6)
            gap = min(
                mujoco.mj_geomDistance(m, d, a, c, 0.05, fromto)
                for a, c in scratch["pairs"]
            )
            closest.append((i, tick.t, gap))

    cfg = episode.EpisodeConfig(terrain=terrain, controller="table2", duration=20.0)
    r = episode.run(cfg, seeds=range(2), nthread=2, on_tick=check)
    fall = np.nan_to_num(r.metrics["fall_time_s"], nan=np.inf)
    # each foot swung past the other at least once in every episode (the
    # rough presets stall some episodes at 4 steps: docs/gait.md)
    assert (r.metrics["steps"] >= 2).all() and r.metrics["steps"].sum() >= 10
    up = [g for i, t, g in closest if t < fall[i] - 0.5]
    assert min(up) > 0.003, min(up)  # mm of clearance at the closest
