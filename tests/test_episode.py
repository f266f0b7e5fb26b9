"""Episode runner: determinism, metrics and trace on short runs."""

import math

import numpy as np
import pytest

from khr3hv import episode
from khr3hv.mcu import ADCConfig


@pytest.fixture(scope="module")
def short():
    cfg = episode.EpisodeConfig(duration=3.0, adc=ADCConfig(noise=0.005))
    return cfg, episode.run(cfg, seeds=[0, 1], trace=True, nthread=2)


def test_metrics_and_trace(short):
    cfg, r = short
    m = r.metrics
    for k in (
        "fell",
        "fall_time_s",
        "steps",
        "distance_m",
        "mean_step_s",
        "mean_transit_delay_s",
        "mean_land_speed_m_s",
        "peak_force_l_n",
        "peak_force_r_n",
    ):
        assert m[k].shape == (2,), k
    assert not m["fell"].any() and np.isnan(m["fall_time_s"]).all()
    assert (m["steps"] >= 1).all()
    tr = r.trace
    n = len(tr["time"])
    assert n == 300
    np.testing.assert_allclose(np.diff(tr["time"]), 0.01)
    assert tr["v_out"].shape == (n, 2, 2) and tr["adc_counts"].shape == (n, 2, 2)
    assert tr["foot_x"].shape == (n, 2, 2) and tr["torso_pos"].shape == (n, 2, 3)
    assert tr["ctl_phase"].shape == (n, 2)
    # the ADC counts are the quantised readout (noise 5 mV ~ 1 count)
    lsb = 5 / 1024
    assert np.abs(tr["adc_counts"] * lsb - tr["v_out"]).max() < 6 * 0.005 + lsb
    assert len(r.per_episode()) == 2 and r.per_episode()[1]["seed"] == 1


def test_deterministic(short):
    cfg, r = short
    again = episode.run(cfg, seeds=[1], trace=True, nthread=1)
    np.testing.assert_array_equal(
        again.trace["torso_pos"][:, 0], r.trace["torso_pos"][:, 1]
    )
    for k, v in again.metrics.items():
        np.testing.assert_array_equal(v[0], r.metrics[k][1])


def test_seed_varies_episode(short):
    _, r = short
    assert not np.array_equal(r.trace["torso_pos"][:, 0], r.trace["torso_pos"][:, 1])


def test_terrain_seed_follows_episode_seed():
    cfg = episode.EpisodeConfig(terrain="non-smooth-hard", duration=0.05)
    r = episode.run(cfg, seeds=[3, 4])
    assert [t["seed"] for t in r.terrains] == [3, 4]


def test_fall_detected():
    # an absurd step length topples the robot
    cfg = episode.EpisodeConfig(
        duration=4.0, controller="open-loop", controller_config={"step_length": 0.09}
    )
    r = episode.run(cfg, seeds=[0])
    assert r.metrics["fell"][0] and 0 < r.metrics["fall_time_s"][0] < 4.0


def test_bad_period():
    cfg = episode.EpisodeConfig(adc=ADCConfig(period=0.0105), duration=0.1)
    with pytest.raises(ValueError, match="multiple of the timestep"):
        episode.run(cfg)


def _feed(force_v_z):
    """Feed one foot's (f_press, V_out, foot z) per 10 ms tick through the
    metrics (the other foot stands loaded); returns the recorded delays."""
    m = episode._Metrics(1, v_ref=0.75, period=0.01)
    pose = np.array([[0.0, 0.0, 0.3]])
    for k, (f, v, z) in enumerate(force_v_z):
        m.update(
            k,
            0.01 * k,
            np.array([[f, 13.0]]),
            np.array([[v, 0.84]]),
            np.array([[z, 0.0]]),
            pose,
            np.array([1.0]),
            np.array([True]),
        )
    return m.touchdowns[0], m.delays[0], m.land_speed[0]


def _air(n=10, rise=0.01):
    return [(0.0, 0.45, rise * i / (n - 1)) for i in range(n)]  # lift and swing


def _step():
    return [(13.0, 0.84, 0.0)] * 5 + _air()


def test_transit_delay_survives_rock_off():
    # touchdown at tick 15 below V_REF; a 50 ms rock off the ground (< MIN_LIFT
    # high) before the weight shift loads it: the delay runs to the crossing
    ticks = _step()
    ticks += [(3.0, 0.5, 0.0)] * 3 + _air(5, rise=0.001)
    ticks += [(6.0, 0.6, 0.0)] * 10 + [(12.0, 0.8, 0.0)] * 2
    td, delays, _ = _feed(ticks)
    assert td == [pytest.approx(0.15)]
    assert delays == [pytest.approx(0.18)]  # crossing at tick 33


def test_transit_delay_dropped_on_real_lift():
    # the landed foot never reaches V_REF and lifts again for a step: no delay
    ticks = _step() + [(3.0, 0.5, 0.0)] * 5 + _air()
    ticks += [(12.0, 0.8, 0.0)] * 2
    td, delays, _ = _feed(ticks)
    assert len(td) == 2 and len(delays) == 1  # only the second touchdown's
    assert delays[0] == pytest.approx(0.0)


def test_landing_speed():
    # lift 10 mm, then down at 2 mm per 10 ms tick: touchdown at 0.2 m/s
    down = [(0.0, 0.45, 0.01 - 0.002 * i) for i in range(1, 5)]
    ticks = _step() + down + [(5.0, 0.6, 0.0)] * 3
    td, _, speed = _feed(ticks)
    assert len(td) == 1
    assert speed == [pytest.approx(0.2)]  # (2 mm - 0 mm) / 10 ms


def test_fall_definition_thresholds():
    from khr3hv import robot

    h = episode.FALL_HEIGHT_FRACTION * robot.STANDING_HEIGHT
    tilt = math.cos(episode.FALL_TILT)
    z = np.array([h + 1e-6, h - 1e-6, h + 0.1, h + 0.1])
    zz = np.array([1.0, 1.0, tilt + 1e-6, tilt - 1e-6])
    np.testing.assert_array_equal(episode.is_fall(z, zz), [False, True, False, True])
    assert not episode.is_fall(robot.STANDING_HEIGHT, 1.0)
