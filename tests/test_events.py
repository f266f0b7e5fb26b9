"""One definition of a gait event (khr3hv.events): the simulation's metrics
(episode.Metrics, on force, one tick at a time) and the hardware analyzer
(hardware.analyze, on voltage, a whole log) find the same events on the same
trace; the thresholds and the fall rule."""

import math

import numpy as np
import pytest

from khr3hv import episode, events, hardware, robot

PERIOD = 0.01
V_REF = 0.75
STAND = (13.0, 0.84, 0.0)  # f_press [N], V_out [V], foot z [m]: loaded
AIR_V = 0.45  # below the contact threshold (0.456 V for the default preset)


def _air(n, rise=0.01):
    return [(0.0, AIR_V, rise * (i + 1) / n) for i in range(n)]


def _touch(n, f=3.0, v=0.5):
    return [(f, v, 0.0)] * n  # in contact, below V_REF


def _left():
    """Steps, bounces, a rock, a lift before V_REF and the MIN_AIR_TIME edge."""
    ticks = [STAND] * 20 + _air(10)
    ticks += _touch(3) + _air(2, rise=0.001) + _touch(5, 6.0, 0.6)  # bounce
    ticks += [STAND] * 10 + _air(3)  # exactly MIN_AIR_TIME in the air
    ticks += [STAND] * 10 + _air(10) + _touch(5) + _air(10)  # lifts before V_REF
    ticks += [STAND] * 8 + _air(2)  # 20 ms: no step
    ticks += [STAND] * 10
    return ticks


def _right():
    ticks = [STAND] * 45 + _air(12) + _touch(4) + [STAND] * 30
    ticks += _air(8) + [STAND] * 30
    return ticks


def _trace():
    left, right = _left(), _right()
    n = max(len(left), len(right))
    left += [STAND] * (n - len(left))
    right += [STAND] * (n - len(right))
    a = np.array([left, right], float).transpose(1, 0, 2)  # (n, foot, quantity)
    t = np.arange(n) * PERIOD
    return t, a[..., 0], a[..., 1], a[..., 2]


def _simulation_steps(t, f, v, z):
    m = episode.Metrics(1, v_ref=V_REF, period=PERIOD)
    pose = np.array([[0.0, 0.0, 0.3]])
    for k in range(len(t)):
        m.update(
            k,
            PERIOD * k,
            f[k][None],
            v[k][None],
            z[k][None],
            pose,
            np.array([1.0]),
            np.array([True]),
        )
    return m


def _hardware_steps(an):
    rows = [
        (float(td), j, float(d))
        for j, foot in enumerate(an.feet)
        for td, d in zip(foot.steps, foot.delays, strict=True)
    ]
    return [[j, td, d] for td, j, d in sorted(rows, key=lambda r: (r[0], r[1]))]


def test_simulation_and_hardware_find_the_same_events():
    t, f, v, z = _trace()
    m = _simulation_steps(t, f, v, z)
    an = hardware.analyze(hardware.Log(t=t, v=v), v_ref=V_REF)
    sim, hw = m.steps[0], _hardware_steps(an)
    np.testing.assert_array_equal(np.array(hw, float), np.array(sim, float))
    assert list(an.touchdowns) == m.touchdowns[0]
    # what the trace holds: 6 steps, the first's delay run across a bounce,
    # one lifted before V_REF
    assert [s[0] for s in sim] == [0, 0, 1, 0, 0, 1]
    delays = np.array([s[2] for s in sim])
    assert np.isnan(delays[3]) and np.isnan(delays).sum() == 1
    assert delays[0] == pytest.approx(0.10)  # 3 + 2 + 5 ticks to the crossing
    # the same detector on arrays, with the heights the simulation has
    ev = events.detect(t, f > events.CONTACT_FORCE, v > V_REF, z)
    np.testing.assert_array_equal(np.array(ev.steps, float), np.array(sim, float))
    assert ev.delays == m.delays[0]


def test_simulated_run_streamed_and_whole_agree():
    r = episode.run(episode.EpisodeConfig(duration=4.0), seeds=[0, 1], trace=True)
    tr, v_ref = r.trace, episode.metric_v_ref(r.config.controller_config)
    assert sum(len(s) for s in r.steps) > 0
    rng = np.random.default_rng(0)
    for s in range(2):
        contact = events.in_contact(tr["f_press"][:, s])
        loaded = tr["v_out"][:, s] > v_ref
        ev = events.detect(tr["time"], contact, loaded, tr["foot_z"][:, s])
        np.testing.assert_array_equal(
            np.array(ev.steps, float).reshape(-1, 3), np.array(r.steps[s], float)
        )
        assert len(ev.touchdowns) == r.metrics["steps"][s]
        # fed in chunks of random length: the same events, contacts included
        d = events.Detector(1)
        cuts = np.sort(rng.choice(len(tr["time"]), 6, replace=False))
        for a, b in zip([0, *cuts], [*cuts, len(tr["time"])], strict=True):
            d.update(
                tr["time"][a:b],
                contact[a:b, None],
                loaded[a:b, None],
                tr["foot_z"][a:b, s, None],
            )
        assert d.events() == ev


def test_thresholds_are_one_set():
    assert episode.CONTACT_FORCE is events.CONTACT_FORCE == 0.1
    assert episode.MIN_AIR_TIME is events.MIN_AIR_TIME == 0.03
    assert episode.MIN_LIFT is events.MIN_LIFT == 0.005
    assert episode.is_fall is events.is_fall
    # the analyzer's contact level is the sensor's V_out at CONTACT_FORCE
    from khr3hv.sensor import SensorParams, steady_state

    vc = hardware.contact_threshold()
    assert vc == float(steady_state(SensorParams(), events.CONTACT_FORCE)["V_out"])
    np.testing.assert_array_equal(
        events.in_contact([0.0, events.CONTACT_FORCE, 0.1001]), [False, False, True]
    )


@pytest.mark.parametrize("period", [0.01, 0.005, 0.001])
def test_min_air_time_edge(period):
    """Out of contact exactly MIN_AIR_TIME (from its first sample to the
    touchdown) is a step, one sample less is not, at any sample period."""
    n_air = round(events.MIN_AIR_TIME / period)
    for air, steps in ((n_air, 1), (n_air - 1, 0)):
        if air < 1:
            continue
        c = np.ones((air + 20, 2), bool)
        c[5 : 5 + air, 0] = False
        t = np.arange(len(c)) * period
        ev = events.detect(t, c, c)
        assert len(ev.steps) == steps, (period, air)
        if steps:
            assert ev.steps[0] == [0, t[5 + air], 0.0]


def test_min_lift_edge():
    c = np.ones((20, 2), bool)
    c[5:10, 0] = False
    t = np.arange(20) * PERIOD
    for rise, steps in ((events.MIN_LIFT, 1), (events.MIN_LIFT - 1e-6, 0)):
        z = np.zeros((20, 2))
        z[7, 0] = rise
        assert len(events.detect(t, c, c, z).steps) == steps
    assert len(events.detect(t, c, c).steps) == 1  # no heights: no MIN_LIFT test


def test_bounce_keeps_the_wait_a_real_lift_ends_it():
    t = np.arange(40) * PERIOD
    c = np.ones((40, 2), bool)
    loaded = np.ones((40, 2), bool)
    c[2:8, 0] = False  # a real lift-off, touchdown at 8
    loaded[2:20, 0] = False  # loaded past V_REF from 20
    c[12:14, 0] = False  # 20 ms bounce
    ev = events.detect(t, c, loaded)
    assert ev.steps == [[0, t[8], t[20] - t[8]]]
    c[12:16, 0] = False  # 40 ms: a real lift-off, a step at 16
    ev = events.detect(t, c, loaded)
    assert [s[1] for s in ev.steps] == [t[8], t[16]]
    assert math.isnan(ev.steps[0][2]) and ev.steps[1][2] == t[20] - t[16]
    # contacts: the one before the first sample starts at it
    assert [(x.i_on, x.i_off, x.step) for x in ev.contacts[0]] == [
        (0, 2, False),
        (8, 12, True),
        (16, None, True),
    ]


def test_fall_rule():
    h = events.FALL_HEIGHT_FRACTION * robot.STANDING_HEIGHT
    tilt = math.cos(events.FALL_TILT)
    z = np.array([h + 1e-6, h - 1e-6, h + 0.1, h + 0.1])
    zz = np.array([1.0, 1.0, tilt + 1e-6, tilt - 1e-6])
    np.testing.assert_array_equal(events.is_fall(z, zz), [False, True, False, True])
    assert not events.is_fall(robot.STANDING_HEIGHT, 1.0)
    assert events.FALL_TILT == math.radians(45)


def test_a_fallen_robot_counts_no_steps():
    t, f, v, z = _trace()
    m = episode.Metrics(1, v_ref=V_REF, period=PERIOD)
    h = events.FALL_HEIGHT_FRACTION * robot.STANDING_HEIGHT
    for k in range(len(t)):
        torso = np.array([[0.0, 0.0, 0.3 if k < 60 else h - 0.01]])
        up, alive = np.array([1.0]), np.array([True])
        m.update(k, PERIOD * k, f[k][None], v[k][None], z[k][None], torso, up, alive)
    out = m.finish(np.zeros(1), np.zeros(1))
    assert out["fell"][0] and out["fall_time_s"][0] == pytest.approx(0.6)
    assert [s[1] for s in m.steps[0]] == pytest.approx([0.30, 0.53, 0.57])
