"""khr3hv.envs: dm_env conformance per terrain preset, specs, seeded resets,
bad arguments, and the replay of an episode.run scenario."""

import unittest

import dm_env
import numpy as np
import pytest
from dm_env import specs, test_utils

from khr3hv import envs, episode, robot
from khr3hv.mcu import ADCConfig

PAPER_PRESETS = ("smooth-hard", "smooth-soft", "non-smooth-hard", "non-smooth-soft")


def _conformance(terrain, **overrides):
    class Conformance(test_utils.EnvironmentTestMixin, unittest.TestCase):
        def make_object_under_test(self):
            # 0.1 s episodes: the 25 random actions below reach LAST twice
            return envs.load("walk", terrain=terrain, seed=1, duration=0.1, **overrides)

        def make_action_sequence(self):
            rng = np.random.default_rng(0)
            spec = self.environment.action_spec()
            for _ in range(25):
                yield rng.uniform(spec.minimum, spec.maximum)

    Conformance.__name__ = Conformance.__qualname__ = "TestConformance_" + (
        terrain.replace("-", "_") + "".join(f"_{v}" for v in overrides.values())
    )
    return Conformance


for _t in PAPER_PRESETS:
    _cls = _conformance(_t)
    globals()[_cls.__name__] = _cls
_cls = _conformance("non-smooth-soft", action_space="primitive")
globals()[_cls.__name__] = _cls
del _t, _cls


@pytest.fixture(scope="module")
def env():
    return envs.load("walk", terrain="non-smooth-soft", seed=5, duration=0.3)


def test_specs(env):
    a = env.action_spec()
    assert isinstance(a, specs.BoundedArray)
    assert a.shape == (robot.NJOINT,) and a.dtype == np.float64
    lo, hi = np.array([robot.JOINT_RANGES[n] for n in robot.ACTUATOR_NAMES]).T
    np.testing.assert_allclose(a.minimum, lo)
    np.testing.assert_allclose(a.maximum, hi)
    o = env.observation_spec()
    assert tuple(o) == envs.OBSERVATIONS
    assert o["foot_adc"].shape == (2,) and o["foot_adc"].dtype == np.int64
    assert o["foot_adc"].minimum == 0 and o["foot_adc"].maximum == 1023
    assert o["foot_volts"].dtype == np.float64
    np.testing.assert_allclose(o["foot_volts"].maximum, 1023 * 5 / 1024)
    for k in ("joint_pos", "joint_vel", "ctrl"):
        assert o[k].shape == (robot.NJOINT,) and o[k].dtype == np.float64
    assert np.isinf(o["joint_vel"].maximum).all()
    np.testing.assert_allclose(o["ctrl"].minimum, lo)
    assert env.reward_spec().dtype == np.float64
    assert env.discount_spec().minimum == 0 and env.discount_spec().maximum == 1
    ts = env.reset()
    for k, spec in o.items():
        spec.validate(ts.observation[k])
    # standing on both feet: the ADC reads the double-support voltage
    assert (ts.observation["foot_adc"] > 50).all()
    # joints as in keyframe `stable` (settled: within 4 mrad of its targets)
    m = env.physics.model
    key = m.key("stable").qpos
    qadr = [m.joint(n).qposadr[0] for n in robot.ACTUATOR_NAMES]
    np.testing.assert_array_equal(ts.observation["joint_pos"], key[qadr])
    np.testing.assert_allclose(
        ts.observation["joint_pos"], robot.ctrl_vector(robot.STABLE_CTRL), atol=4e-3
    )
    np.testing.assert_allclose(
        ts.observation["ctrl"], robot.ctrl_vector(robot.STABLE_CTRL)
    )


def test_primitive_action_space():
    e = envs.load("walk", seed=0, duration=0.05, action_space="primitive")
    a = e.action_spec()
    assert a.shape == (5,) and a.name == ",".join(envs.PRIMITIVE_NAMES)
    e.reset()
    ts = e.step(np.array([0.1, 0.0, 0.0, 0.0, 0.02]))
    c = ts.observation["ctrl"]
    j = {n: i for i, n in enumerate(robot.ACTUATOR_NAMES)}
    # roll r: hip roll -r, ankle roll +r; a lifted right foot bends its knee more
    assert c[j["left_hip_roll"]] == pytest.approx(-0.1)
    assert c[j["right_ankle_roll"]] == pytest.approx(0.1)
    assert c[j["right_knee"]] > c[j["left_knee"]] + 0.1
    assert c[j["head_yaw"]] == 0


def test_seeded_resets_are_deterministic(env):
    def rollout(seed):
        ts = env.reset(seed=seed)
        obs = [ts.observation]
        rng = np.random.default_rng(9)
        spec = env.action_spec()
        while not ts.last():
            ts = env.step(rng.uniform(spec.minimum, spec.maximum) * 0.2)
            obs.append(ts.observation)
        return env.episode_seed, np.array(
            [np.concatenate(list(o.values())) for o in obs]
        )

    s1, a = rollout(11)
    s2, b = rollout(12)
    s3, c = rollout(11)
    assert (s1, s2, s3) == (11, 12, 11)
    assert len(a) == env.step_limit + 1 == 31
    np.testing.assert_array_equal(a, c)
    assert not np.array_equal(a, b)  # other perturbation, terrain and noise
    env.reset(seed=11)
    p11 = env.torso_pos
    env.reset(seed=12)
    assert 0 < np.abs(env.torso_pos[:2] - p11[:2]).max() <= 2 * 0.002
    # plain resets go on from the last seed
    env.reset()
    assert env.episode_seed == 13
    fresh = envs.load("walk", terrain="non-smooth-soft", seed=5, duration=0.3)
    fresh.reset()
    fresh.reset()
    assert fresh.episode_seed == 6


def test_terrain_seed_follows_episode_seed(env):
    env.reset(seed=1)
    h1 = env.physics.model.hfield_data.copy()
    env.reset(seed=2)
    h2 = env.physics.model.hfield_data.copy()
    assert h1.shape == h2.shape and not np.array_equal(h1, h2)
    fixed = envs.load("walk", terrain="non-smooth-soft", vary_terrain_seed=False)
    fixed.reset(seed=1)
    g1 = fixed.physics.model.hfield_data.copy()
    fixed.reset(seed=2)
    np.testing.assert_array_equal(g1, fixed.physics.model.hfield_data)


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        (dict(terrain="lava"), "terrain"),
        (dict(duration=0.0), "duration"),
        (dict(duration=float("nan")), "duration"),
        (dict(perturb_xy=1.0), "perturb_xy"),
        (dict(energy_weight=-1.0), "energy_weight"),
        (dict(action_space="torque"), "action_space"),
        (dict(sensor="nope"), "sensor"),
        (dict(pads="triple"), "pads"),
        (dict(adc=dict(bits=40)), "bits"),
        (dict(adc=ADCConfig(period=0.0105)), "adc.period"),
        (dict(frobnicate=1), "frobnicate"),
        (dict(seed=1.5), "seed"),
    ],
)
def test_bad_arguments(kw, match):
    with pytest.raises(envs.EnvConfigError, match=match):
        envs.load("walk", **kw)


def test_unknown_env_and_bad_actions(env):
    with pytest.raises(envs.EnvConfigError, match="run"):
        envs.load("run")
    assert issubclass(envs.EnvConfigError, ValueError)
    env.reset()
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(3))
    with pytest.raises(ValueError, match="NaN"):
        env.step(np.full(robot.NJOINT, np.nan))
    with pytest.raises(envs.EnvConfigError, match="seed"):
        env.reset(seed="a")


def test_replays_episode_run_trajectory():
    """The table2 targets of an episode.run scenario, replayed through the
    environment, give the same torso trajectory and the same ADC samples."""
    seed = 4
    env = envs.load(
        "walk",
        terrain="non-smooth-soft",
        seed=seed,
        duration=1.5,
        adc=ADCConfig(noise=0.005),
        energy_weight=0.0,
        fall_penalty=0.0,
        progress_weight=1.0,
    )
    torso = env.physics.model.body(robot.TORSO_BODY).id
    ctrls, pos, counts = [], [], []

    def on_tick(t):
        ctrls.append(t.batch.bind("ctrl")[0].copy())
        pos.append(t.batch.bind("xpos")[0, torso].copy())
        counts.append(t.adc_counts[0].copy())

    r = episode.run(env.config.episode_config(), seeds=[seed], on_tick=on_tick)
    assert len(ctrls) == env.step_limit == 150
    ts = env.reset()
    got_pos, got_counts, ret = [env.torso_pos], [ts.observation["foot_adc"]], 0.0
    for c in ctrls:
        ts = env.step(c)
        ret += ts.reward
        got_pos.append(env.torso_pos)
        got_counts.append(ts.observation["foot_adc"])
    assert ts.last() and ts.discount == 1.0
    np.testing.assert_allclose(np.array(got_pos[:-1]), np.array(pos), rtol=0, atol=1e-9)
    np.testing.assert_array_equal(np.array(got_counts[:-1]), np.array(counts))
    # the reward's progress term sums to run's forward progress
    assert ret == pytest.approx(r.metrics["distance_m"][0], abs=1e-9)
    # the policy wrapper reproduces the controller's targets
    policy = envs.ControllerPolicy(env)
    ts = env.reset(seed=seed)
    acts = []
    while not ts.last():
        acts.append(policy(ts))
        ts = env.step(acts[-1])
    np.testing.assert_array_equal(np.array(acts), np.array(ctrls))


def _tipping_action(e):
    """Hips fully back and knees straight: the robot tips over."""
    lo = e.action_spec().minimum.copy()
    act = robot.ctrl_vector(robot.STABLE_CTRL)
    for s in robot.SIDES:
        i = robot.ACTUATOR_NAMES.index(f"{s}_hip_pitch")
        act[i] = lo[i]
    return act


def test_fall_terminates_with_penalty():
    e = envs.load("walk", seed=0, duration=3.0, fall_penalty=5.0, energy_weight=0.0)
    ts = e.reset()
    act = _tipping_action(e)
    rewards = []
    while not ts.last():
        ts = e.step(act)
        rewards.append(ts.reward)
    assert e.fell and ts.discount == 0.0
    assert len(rewards) < e.step_limit
    assert rewards[-1] < -4.0  # the penalty lands on the fall tick
    assert ts.step_type == dm_env.StepType.LAST
    assert e.step(act).first()


def test_a_fall_on_the_last_tick_is_a_termination():
    """discount 0 whenever the robot falls, the last tick included (the time
    limit's truncation, discount 1, does not hide it)."""
    e = envs.load("walk", seed=0, duration=3.0)
    act = _tipping_action(e)
    e.reset()
    n = 0
    while not e.fell:
        e.step(act)
        n += 1
    short = envs.load("walk", seed=0, duration=n * e.control_period)
    ts = short.reset()
    while not ts.last():
        ts = short.step(act)
    assert short.fell and short.task.ticks == short.step_limit == n
    assert ts.discount == 0.0
    long = envs.load("walk", seed=0, duration=(n - 1) * e.control_period)
    ts = long.reset()
    while not ts.last():
        ts = long.step(act)
    assert not long.fell and ts.discount == 1.0


def test_example_script_runs():
    import subprocess
    import sys
    from pathlib import Path

    script = Path(__file__).parents[1] / "scripts" / "env_example.py"
    p = subprocess.run(
        [sys.executable, str(script), "--episodes", "1", "--duration", "0.2"],
        capture_output=True,
        text=True,
    )
    assert p.returncode == 0, p.stderr
    assert "random   mean return" in p.stdout and "table2   mean return" in p.stdout


def test_walk_fields_declared_and_docs_table_is_generated():
    import dataclasses
    import pathlib

    from khr3hv import fields

    declared = fields.limits(envs.WalkConfig)
    # terrain and adc are sections the scenario loader reads and checks
    undeclared = {f.name for f in dataclasses.fields(envs.WalkConfig)} - set(declared)
    assert undeclared == {"terrain", "adc"}
    assert all(lim.help for lim in declared.values())
    doc = (pathlib.Path(__file__).parents[1] / "docs" / "envs.md").read_text()
    assert fields.markdown_table(envs.WalkConfig) in doc
    with pytest.raises(envs.EnvConfigError, match=r"^fall_penalty = -1.0 is out of"):
        envs.WalkConfig(fall_penalty=-1.0)
