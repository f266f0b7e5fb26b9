"""Scenario: the table2 robot walks the paper's four grounds for 20 s.

Seeds 0..4 per preset vary the ADC noise (5 mV, ~1 count), the rough height
field (terrains.replace(t, seed=s)) and the initial torso offset/heading
(+-2 mm, +-0.02 rad). The 5 episodes of a preset run in one Batch.

On the smooth presets the gait is held to no fall and a speed floor. On the
non-smooth presets the paper's table2 alone is not fall-free (docs/gait.md);
what is checked there is the paper's argument, measured: the sensor-paced
gait falls less often than the same primitive on a clock and gets further.
With the IMU balance layer (its step adapted to the ground) the same seeds
walk both non-smooth presets without a fall or a stall, and smooth ground
faster.
"""

import functools

import numpy as np
import pytest

from khr3hv import episode
from khr3hv.mcu import ADCConfig

SEEDS = range(5)
DURATION = 20.0


@functools.cache  # a run serves every test that asks for it (smooth-hard + imu: two)
def _run(terrain, controller, balance="none"):
    cfg = episode.EpisodeConfig(
        terrain=terrain,
        controller=controller,
        controller_config={"balance": balance},
        duration=DURATION,
        adc=ADCConfig(noise=0.005),
    )
    return episode.run(cfg, seeds=SEEDS, nthread=2)


@pytest.mark.slow
@pytest.mark.parametrize(
    "terrain", ["smooth-hard", "smooth-soft", "non-smooth-hard", "non-smooth-soft"]
)
def test_table2_with_the_imu_walks_every_ground(terrain):
    r = _run(terrain, "table2", "imu")
    m = r.metrics
    assert not m["fell"].any() and not m["diverged"].any(), r.per_episode()
    speed = m["distance_m"] / DURATION
    # no stall (below 0.02 m/s counts as one; 0.0205-0.038 measured); smooth
    # ground at the pace of the layer's calm 55 mm steps (0.049-0.057 m/s
    # measured, 0.047-0.055 over seeds 0..39)
    floor = 0.045 if terrain.startswith("smooth") else 0.02
    assert (speed >= floor).all(), speed


@pytest.mark.slow
@pytest.mark.parametrize("terrain", ["smooth-hard", "smooth-soft"])
def test_table2_walks_smooth_ground(terrain):
    r = _run(terrain, "table2")
    m = r.metrics
    assert not m["fell"].any(), r.per_episode()
    speed = m["distance_m"] / DURATION
    assert (speed >= 0.04).all(), speed  # 40 mm steps, about 0.9 s each
    assert (m["steps"] >= 20).all(), m["steps"]
    # the transit delay is measured where a touchdown is followed by V_REF
    d = m["mean_transit_delay_s"]
    assert np.isfinite(d).all() and (d >= 0).all(), d


@pytest.mark.slow
@pytest.mark.parametrize("terrain", ["non-smooth-hard", "non-smooth-soft"])
def test_sensors_beat_the_clock_on_rough_ground(terrain):
    sensed, clock = _run(terrain, "table2"), _run(terrain, "open-loop")
    falls = int(sensed.metrics["fell"].sum()), int(clock.metrics["fell"].sum())
    assert falls[0] < falls[1], falls
    # and gets further (medians 0.39 / 0.33 m on non-smooth-hard, where
    # table2 alone falls in 4 of these 5 seeds; means over 40 seeds 0.64 /
    # 0.22 m)
    far = sensed.metrics["distance_m"], clock.metrics["distance_m"]
    assert np.median(far[0]) > np.median(far[1]), far
    # the walk is on the bumps: past the 5 cm flat start
    assert (sensed.metrics["distance_m"] > 0.1).sum() >= 3, sensed.per_episode()


@pytest.mark.slow
@pytest.mark.parametrize("terrain", ["non-smooth-hard", "non-smooth-soft"])
def test_sensor_pacing_takes_longer_steps_on_rough_ground(terrain):
    """The paper's claim, with the gait that walks these seeds without a
    fall (table2 + imu; table2 alone falls in 3-4 of these 5 seeds, and a
    fall cuts its steps short): the sensors wait longer on the bumps."""
    rough = _run(terrain, "table2", "imu").metrics["mean_step_s"]
    smooth = _run("smooth-hard", "table2", "imu").metrics["mean_step_s"]
    # 0.92 and 1.05 s against 0.91 s measured
    assert np.mean(rough) > np.mean(smooth), (rough, smooth)


@pytest.mark.slow
@pytest.mark.parametrize(
    "terrain", ["smooth-hard", "smooth-soft", "non-smooth-hard", "non-smooth-soft"]
)
def test_feet_never_touch(terrain):
    """10 s of table2 walking (about 10 steps an episode): the two feet
    (sole, pad and sole-point geoms) stay apart, in double support and while
    one swings past the other, for as long as the robot is up (a falling
    robot may fold its legs), over every step taken."""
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

    cfg = episode.EpisodeConfig(terrain=terrain, controller="table2", duration=10.0)
    r = episode.run(cfg, seeds=range(2), nthread=2, on_tick=check)
    fall = np.nan_to_num(r.metrics["fall_time_s"], nan=np.inf)
    # each foot swung past the other at least once in every episode
    assert (r.metrics["steps"] >= 2).all() and r.metrics["steps"].sum() >= 10
    up = [g for i, t, g in closest if t < fall[i] - 0.5]
    assert min(up) > 0.003, min(up)  # mm of clearance at the closest
