"""Episode runner: determinism, metrics and trace on short runs."""

import math

import numpy as np
import pytest
from _common import EPISODE_METRICS

from khr3hv import episode, robot, terrains
from khr3hv.mcu import ADCConfig


@pytest.fixture(scope="module")
def short():
    cfg = episode.EpisodeConfig(duration=3.0, adc=ADCConfig(noise=0.005))
    return cfg, episode.run(cfg, seeds=[0, 1], trace=True, nthread=2)


def test_metrics_and_trace(short):
    cfg, r = short
    m = r.metrics
    for k in (
        *EPISODE_METRICS,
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
    # lifting a foot with almost no weight shift topples the robot
    over = {"shift_roll": 0.01, "com_target": -0.05, "lift_height": 0.04}
    cfg = episode.EpisodeConfig(
        duration=4.0, controller="open-loop", controller_config=over
    )
    r = episode.run(cfg, seeds=[0])
    assert r.metrics["fell"][0] and 0 < r.metrics["fall_time_s"][0] < 4.0


def test_bad_period():
    cfg = episode.EpisodeConfig(adc=ADCConfig(period=0.0105), duration=0.1)
    with pytest.raises(ValueError, match="multiple of the timestep"):
        episode.run(cfg)


@pytest.mark.parametrize(
    "field, value",
    [
        ("duration", -1),
        ("duration", 0.0),
        ("duration", 3601.0),
        ("duration", math.nan),
        ("duration", math.inf),
        ("duration", True),
        ("duration", "3"),
        ("perturb_xy", 10),
        ("perturb_xy", -0.001),
        ("perturb_xy", math.nan),
        ("perturb_yaw", 4.0),
        ("perturb_yaw", -0.1),
        ("vary_terrain_seed", "no"),
        ("vary_terrain_seed", 1),
        ("vary_terrain_seed", None),
    ],
)
def test_bad_config_field_is_named(field, value):
    from khr3hv.config import EpisodeFields, limit

    with pytest.raises(ValueError) as e:
        episode.EpisodeConfig(**{"duration": 0.05, field: value})
    msg = str(e.value)
    assert msg.startswith(f"EpisodeConfig.{field} = {value!r}"), msg
    # the configuration's own limits (khr3hv.config), not a copy
    assert msg.endswith(f"must be {limit(EpisodeFields, field).words()}"), msg


@pytest.mark.parametrize("seed", [1.7, 2.0, -1, True, "1", None, np.float64(3)])
def test_bad_seed_is_named(seed):
    with pytest.raises(ValueError) as e:
        episode.run(episode.EpisodeConfig(duration=0.05), seeds=[0, seed])
    assert str(e.value).startswith(f"seeds[1] = {seed!r}"), str(e.value)
    assert "an integer in [0, 2147483647]" in str(e.value)


def test_numpy_integer_seeds_and_wide_yaw_accepted():
    # perturb_yaw up to pi, as khr3hv.sweep and khr3hv.envs pass it
    cfg = episode.EpisodeConfig(duration=0.02, perturb_yaw=1.0)
    r = episode.run(cfg, seeds=np.arange(2))
    assert r.seeds == [0, 1] and all(type(s) is int for s in r.seeds)


@pytest.mark.parametrize(
    "duration, period", [(0.015, 0.01), (0.005, 0.01), (0.05, 0.02), (1.0001, 0.01)]
)
def test_duration_must_be_whole_control_periods(duration, period):
    cfg = episode.EpisodeConfig(duration=duration, adc=ADCConfig(period=period))
    ticks = []
    with pytest.raises(ValueError, match="whole number of control periods") as e:
        episode.run(cfg, on_tick=ticks.append)
    assert str(e.value).startswith(f"EpisodeConfig.duration = {duration!r}")
    assert ticks == []


def test_duration_simulated_is_the_one_asked():
    # float noise in duration / period is not an error: 0.3 s is 30 ticks
    r = episode.run(episode.EpisodeConfig(duration=0.1 + 0.2), trace=True)
    assert len(r.trace["time"]) == 30
    r = episode.run(
        episode.EpisodeConfig(duration=0.06, adc=ADCConfig(period=0.02)), trace=True
    )
    np.testing.assert_allclose(r.trace["time"], [0, 0.02, 0.04])


def _feed(force_v_z):
    """Feed one foot's (f_press, V_out, foot z) per 10 ms tick through the
    metrics (the other foot stands loaded); returns the recorded delays."""
    m = episode.Metrics(1, v_ref=0.75, period=0.01)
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


def test_perturbation_turns_the_keyframe_about_world_z():
    """The seed's heading composes with the keyframe's settled orientation:
    the torso keeps its pitch and roll, so the soles start flat on the
    ground (replacing the quaternion tilted them and, on the rough presets,
    pushed a sole edge 0.5 mm into the ground and launched the robot)."""
    import mujoco

    from khr3hv import scene

    m = scene.build_model(terrain="non-smooth-soft")
    d = mujoco.MjData(m)
    robot.reset(m, d, "stable")
    soles = {m.body(b).id for b in robot.SOLE_BODIES.values()}
    feet = {g for g in range(m.ngeom) if m.geom_bodyid[g] in soles}

    def depth():
        return max(-c.dist for c in d.contact[: d.ncon] if {c.geom1, c.geom2} & feet)

    key_zaxis = d.xmat[m.body(robot.TORSO_BODY).id].reshape(3, 3)[:, 2].copy()
    key_depth = depth()  # the keyframe settled on scene.xml's softer floor
    cfg = episode.EpisodeConfig(perturb_xy=0.002, perturb_yaw=0.02)
    episode.perturb_root(d.qpos, 0, 0, cfg)
    mujoco.mj_forward(m, d)
    zaxis = d.xmat[m.body(robot.TORSO_BODY).id].reshape(3, 3)[:, 2]
    assert zaxis[2] == pytest.approx(key_zaxis[2], abs=1e-12)  # same tilt
    assert np.linalg.norm(d.qpos[3:7]) == pytest.approx(1.0)
    assert depth() < key_depth + 5e-5
    r = episode.run(
        episode.EpisodeConfig(terrain="non-smooth-soft", duration=0.3), trace=True
    )
    assert abs(r.trace["torso_pos"][-1, 0, 0] - r.trace["torso_pos"][0, 0, 0]) < 1e-3


def test_open_loop_has_no_threshold_but_is_measured_like_table2():
    """open-loop takes no v_ref (the CLI's --v-ref refuses it); its transit
    delay is measured against table2's default V_REF."""
    from khr3hv import controllers
    from khr3hv.scenario import ScenarioError, resolve

    with pytest.raises(TypeError):
        controllers.OpenLoopConfig(v_ref=0.7)
    assert episode.metric_v_ref(controllers.OpenLoopConfig()) == 0.75
    assert episode.metric_v_ref(controllers.Table2Config(v_ref=0.7)) == 0.7
    with pytest.raises(ScenarioError, match="no v_ref"):
        resolve(None, controller="open-loop", v_ref=0.7)


def test_the_edge_watch_counts_a_walking_torso_only():
    """Near the edge while up and upright: counted; the same place with the
    torso tipped past EDGE_TILT, or fallen: not; and only every EDGE_EVERY
    ticks."""
    import math

    ground = terrains.replace(
        terrains.get("smooth-hard"), extent=(2.0, 2.0), center=(0.8, 0.0)
    )
    watch = episode._EdgeWatch([ground] * 3)
    xy = np.array([[-0.15, 0.0]] * 3)  # 0.05 m inside the back edge
    tipped = math.cos(episode.EDGE_TILT) - 0.01
    zz = np.array([1.0, tipped, 1.0])
    up = np.array([True, True, False])
    watch.update(1, xy, zz, up)  # not a sampled tick
    assert np.isinf(watch.least).all()
    watch.update(0, xy, zz, up)
    assert watch.least[0] == pytest.approx(0.05)
    assert np.isinf(watch.least[1:]).all()
    with pytest.warns(episode.GroundEdgeWarning, match=r"seeds \[7\]: "):
        watch.warn([7, 8, 9])


def test_a_walk_off_the_ground_is_warned_of():
    """A ground shorter than the walk: the robot walks off its front edge
    (0.25 m ahead) within 10 s, and the run says so; the first second of
    the same walk (its torso 0.2 m or more inside) says nothing."""
    import warnings

    ground = terrains.replace(
        terrains.get("smooth-hard"), extent=(0.5, 0.6), center=(0.0, 0.0)
    )
    cfg = episode.EpisodeConfig(terrain=ground, duration=10.0)
    with pytest.warns(episode.GroundEdgeWarning, match=r"seeds \[0\]: .*extent"):
        r = episode.run(cfg, seeds=[0])
    assert r.metrics["distance_m"][0] > 0.2
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        episode.run(episode.replace(cfg, duration=1.0), seeds=[0])
