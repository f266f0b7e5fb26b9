"""dm_env environments on the khr3hv scene, through dm-control.

    env = khr3hv.envs.load("walk", terrain="non-smooth-soft", seed=0)
    ts = env.reset()
    while not ts.last():
        ts = env.step(policy(ts))

The environment is a `dm_control.rl.control.Environment` over a
`dm_control.mujoco.Physics` made from `khr3hv.scene.build_model`, stepped as
`khr3hv.episode.run` steps its batch: 1 ms physics, one control tick per ADC
period (10 substeps of mj_step), the initial state from keyframe `stable` plus
the episode seed's perturbation, the terrain seeded by the episode seed when
vary_terrain_seed. Replaying run's servo targets gives run's trajectory.
docs/envs.md describes observations, actions, reward and termination.
"""

from __future__ import annotations

import collections
import dataclasses
import math
import warnings
from dataclasses import dataclass
from typing import Any

import dm_env
import mujoco
import numpy as np
from dm_env import specs

from khr3hv import config, episode, robot, scene, terrains
from khr3hv.config import PADS, EpisodeFields
from khr3hv.fields import Limit, Text, field, out_of_range
from khr3hv.imu import IMU, period_means
from khr3hv.mcu import MCU, ADCConfig
from khr3hv.policies import ControllerPolicy, RandomPolicy, run_episode
from khr3hv.sensor import DEFAULT_PRESET
from khr3hv.spaces import (
    ACTION_SPACES,
    OBSERVATIONS,
    PRIMITIVE_COLUMNS,
    PRIMITIVE_MAX,
    PRIMITIVE_MIN,
    PRIMITIVE_NAMES,
    EnvConfigError,
    primitive_targets,
)

# dm_control probes for an OpenGL backend at import; without a display GLFW
# warns, which is harmless until something renders.
with warnings.catch_warnings():
    warnings.filterwarnings("ignore", message=".*DISPLAY environment variable")
    from dm_control import mujoco as dm_mujoco
    from dm_control.mujoco import wrapper
    from dm_control.rl import control


def _bad(name: str, value: Any, allowed: str) -> EnvConfigError:
    return EnvConfigError(str(out_of_range(name, value, allowed)))


@dataclass(kw_only=True, frozen=True)
class WalkConfig(EpisodeFields):
    """The `walk` task. Its scenario fields are khr3hv.config's (the run
    fields of EpisodeFields: duration [s], perturb_xy [m], perturb_yaw [rad],
    vary_terrain_seed; checked as a scenario's are) and

    terrain: preset name, .toml path or Terrain; sensor: preset name or
      sensor .toml file; pads; adc (ADCConfig or a dict of its fields; its
      period is the control period).
    action_space: "servo" (17 targets [rad]) or "primitive" (5 posture
      parameters of the Table II primitive, PRIMITIVE_NAMES).
    Reward per control tick: progress_weight * torso dx [m]
      - energy_weight * actuator work [J] - fall_penalty on the fall tick.
    terminate_on_fall: end the episode (discount 0) at a fall.
    """

    # a preset name, .toml path or Terrain: the scenario loader checks it
    terrain: Any = "smooth-hard"
    sensor: str = field(
        DEFAULT_PRESET, Text(help="sensor preset name or sensor .toml file")
    )
    pads: str = field(
        "single", Limit(str, choices=PADS, help="one pad per foot or four, summed")
    )
    # an ADCConfig or a dict of its fields: the scenario loader checks it
    adc: ADCConfig = dataclasses.field(default_factory=ADCConfig)
    action_space: str = field(
        "servo",
        Limit(str, choices=ACTION_SPACES, help="17 servo targets or 5 posture params"),
    )
    progress_weight: float = field(
        100.0, Limit(float, 0.0, None, unit="per m", help="reward for torso dx")
    )
    energy_weight: float = field(
        0.1, Limit(float, 0.0, None, unit="per J", help="cost of actuator work")
    )
    fall_penalty: float = field(
        1.0, Limit(float, 0.0, None, help="cost on the tick of a fall")
    )
    terminate_on_fall: bool = field(
        True, Limit(bool, help="a fall ends the episode (discount 0)")
    )

    def __post_init__(self) -> None:
        try:
            super().__post_init__()  # checks every declared field
        except ValueError as e:
            raise EnvConfigError(str(e).removeprefix("WalkConfig.")) from None
        # the scenario's sections, read by the scenario loader
        if isinstance(self.adc, ADCConfig):
            object.__setattr__(self, "adc", dataclasses.asdict(self.adc))
        if not isinstance(self.adc, dict):
            raise _bad("adc", self.adc, "an ADCConfig or a dict of its fields")
        tables = {
            "sensor": {"preset": self.sensor, "pads": self.pads},
            "adc": self.adc,
            "run": {"duration": self.duration},
        }
        if not isinstance(self.terrain, terrains.Terrain):
            tables["terrain"] = self.terrain
        try:
            sc = config.load(tables, labels=_LABELS)
        except config.ConfigError as e:
            raise EnvConfigError(str(e)) from None
        object.__setattr__(self, "adc", sc.adc)
        if not isinstance(self.terrain, terrains.Terrain):
            object.__setattr__(self, "terrain", sc.terrain.ground)
        object.__setattr__(self, "_sensor_params", sc.sensor.params)

    @property
    def sensor_params(self):
        """The resolved sensor.SensorParams."""
        return self._sensor_params

    def episode_config(self, controller: str = "table2", **changes):
        """The khr3hv.episode.EpisodeConfig of the same scenario."""
        return episode.EpisodeConfig(
            terrain=self.terrain,
            controller=controller,
            adc=self.adc,
            sensor=self.sensor_params,
            pads=self.pads,
            **config.episode_fields(self),
            **changes,
        )


# errors name the override, not the scenario table it is checked in
_LABELS = {
    "sensor.preset": "sensor",
    "sensor.pads": "pads",
    "run.duration": "duration",
    "terrain": "terrain",
    **{f"adc.{f.name}": f"adc.{f.name}" for f in dataclasses.fields(ADCConfig)},
}


def _episode_terrain(config: WalkConfig, seed: int):
    t = config.terrain
    return terrains.replace(t, seed=int(seed)) if config.vary_terrain_seed else t


def _build(config: WalkConfig, terrain) -> mujoco.MjModel:
    return scene.build_model(
        terrain=terrain, sensor=config.sensor_params, pads=config.pads
    )


class WalkPhysics(dm_mujoco.Physics):
    """The scene's physics, stepped as khr3hv.episode.run steps its batch:
    plain mj_step substeps, the actuators' work |force * velocity| dt summed
    over them, and no further step once MuJoCo warns of an unstable state
    (`diverged`). A reset forwards with actuation, as run's initial state
    does (dm_control's default disables it)."""

    work = 0.0
    diverged = False

    def after_reset(self) -> None:
        mujoco.mj_forward(self.model.ptr, self.data.ptr)

    def step(self, nstep: int = 1) -> None:
        m, d = self.model.ptr, self.data.ptr
        dt = m.opt.timestep
        self.work = 0.0
        for _ in range(nstep):
            if self.diverged:
                return
            mujoco.mj_step(m, d)
            if any(d.warning[w].number > 0 for w in episode.UNSTABLE_WARNINGS):
                self.diverged = True
                return
            self.work += dt * float(
                np.abs(d.actuator_force * d.actuator_velocity).sum()
            )


class Walk(control.Task):
    """`walk`: observations, actions, reward and termination; the episode's
    initial state (keyframe `stable` and the episode seed's perturbation, its
    terrain when vary_terrain_seed), MCU and fall bookkeeping. Episode i uses
    seed `seed` + i; `next_seed` sets the next one."""

    def __init__(self, config: WalkConfig, seed: int = 0):
        super().__init__()
        self.config = config
        self.next_seed = int(seed)
        self.episode_seed: int | None = None
        self.mcu = MCU(config.adc, nsim=1, nchannel=2, seed=0)
        self.imu = IMU(nsim=1, seed=0)  # the datasheet part (khr3hv.imu)
        self.period = config.adc.period
        # a tick count, not time / period (whose float quotient may round up)
        self.step_limit = round(config.duration / config.adc.period)
        self.ticks = 0
        self.fell = False
        self._terrain = None  # metadata of the terrain in the model

    def index(self, model: mujoco.MjModel, terrain) -> None:
        """Addresses in a model built for this task (on `terrain`)."""
        self._terrain = terrain.metadata()
        self.torso = model.body(robot.TORSO_BODY).id
        self.root = int(model.joint(robot.ROOT_JOINT).qposadr[0])
        jnt = model.actuator_trnid[:, 0]
        self.qadr = model.jnt_qposadr[jnt].copy()
        self.vadr = model.jnt_dofadr[jnt].copy()
        self.ctrl_lo = model.actuator_ctrlrange[:, 0].copy()
        self.ctrl_hi = model.actuator_ctrlrange[:, 1].copy()
        self.sadr = episode.sensor_slices(model, self.config.pads)
        self.imu_adr = [int(model.sensor(n).adr[0]) for n in robot.IMU_SENSORS]
        self.root_dof = int(model.joint(robot.ROOT_JOINT).dofadr[0])
        self.key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "stable")

    def _set_terrain(self, physics, terrain) -> None:
        """The episode's terrain into the model in place: a seeded terrain
        differs from the last only in model arrays of equal size (height
        field data), which are copied over."""
        if terrain.metadata() == self._terrain:
            return
        new = _build(self.config, terrain)
        m = physics.model.ptr
        diffs = terrains.differing_fields([m, new])
        if diffs is None:
            raise RuntimeError(
                f"terrain {terrain.kind!r} with another seed changed the model's "
                "sizes; the environment cannot swap it in place"
            )
        for name in diffs:
            getattr(m, name)[...] = getattr(new, name)
        self._terrain = terrain.metadata()

    # -- control.Task --------------------------------------------------------

    def initialize_episode(self, physics) -> None:
        """Inside dm_control's reset context: after mj_resetData, before
        WalkPhysics.after_reset's forward."""
        s = self.next_seed
        self.next_seed += 1
        self.episode_seed = s
        self._set_terrain(physics, _episode_terrain(self.config, s))
        m, d = physics.model.ptr, physics.data.ptr
        mujoco.mj_resetDataKeyframe(m, d, self.key)
        episode.perturb_root(d.qpos, self.root, s, self.config)
        physics.diverged = False
        physics.work = 0.0
        self.mcu.seeds = [s]
        self.mcu.reset()
        self.imu.seeds = [s]
        self.imu.reset()
        self.imu_prev = None
        self.fell = self.fell_now = False
        self.ticks = 0
        self.x = self.x_prev = None
        self._sampled = False

    def _sample(self, physics) -> None:
        """One ADC sample per control tick (the first after the reset's
        forward, then one after each step)."""
        if self._sampled:
            return
        d = physics.data.ptr
        _, v = episode.foot_readings(d.sensordata, self.sadr)
        counts, volts = self.mcu.read(v[None])
        self.adc_counts, self.adc_volts = counts[0], volts[0]
        # the IMU as episode.run reads it: the period's mean after the first
        q1 = d.xquat[self.torso][None].copy()
        v1 = d.qvel[self.root_dof : self.root_dof + 3][None].copy()
        if self.imu_prev is None:
            g, a = self.imu_adr
            true = d.sensordata[None, g : g + 3], d.sensordata[None, a : a + 3]
        else:
            true = period_means(self.imu_prev[0], q1, self.imu_prev[1], v1, self.period)
        self.imu_prev = (q1, v1)
        self.imu_values = self.imu.read(*true)[1][0]
        self.x = float(d.xpos[self.torso, 0])
        self._sampled = True

    def action_spec(self, physics):
        if self.config.action_space == "primitive":
            return specs.BoundedArray(
                (len(PRIMITIVE_NAMES),),
                np.float64,
                PRIMITIVE_MIN,
                PRIMITIVE_MAX,
                name=",".join(PRIMITIVE_NAMES),
            )
        return specs.BoundedArray(
            (len(self.ctrl_lo),),
            np.float64,
            self.ctrl_lo,
            self.ctrl_hi,
            name=",".join(robot.ACTUATOR_NAMES),
        )

    def to_ctrl(self, action) -> np.ndarray:
        a = np.asarray(action, dtype=np.float64)
        spec = self.action_spec(None)
        if a.shape != spec.shape:
            raise ValueError(f"action has shape {a.shape}; expected {spec.shape}")
        if not np.isfinite(a).all():
            raise ValueError("action holds NaN or inf")
        if self.config.action_space == "primitive":
            a = primitive_targets(np.clip(a, PRIMITIVE_MIN, PRIMITIVE_MAX))
        # MuJoCo clamps ctrl to ctrlrange too: clipping changes nothing
        return np.clip(a, self.ctrl_lo, self.ctrl_hi)

    def before_step(self, action, physics) -> None:
        self._sample(physics)
        physics.data.ptr.ctrl[:] = self.to_ctrl(action)
        self.x_prev = self.x

    def after_step(self, physics) -> None:
        self.ticks += 1
        self._sampled = False
        self._sample(physics)
        d = physics.data.ptr
        fall = episode.is_fall(d.xpos[self.torso, 2], d.xmat[self.torso, 8])
        self.fell_now = not self.fell and bool(fall)
        self.fell |= self.fell_now

    def get_reward(self, physics) -> float:
        c = self.config
        r = c.progress_weight * (self.x - self.x_prev)
        r -= c.energy_weight * physics.work
        if self.fell_now:
            r -= c.fall_penalty
        return float(r)

    def get_termination(self, physics):
        """0 at a fall (terminate_on_fall) or an unstable state, also on the
        last tick; 1 (truncation) at the time limit; else None. The task
        keeps the limit: dm_control's is checked before the termination."""
        if physics.diverged or (self.fell and self.config.terminate_on_fall):
            return 0.0
        if self.ticks >= self.step_limit:
            return 1.0
        return None

    def get_observation(self, physics):
        self._sample(physics)
        d = physics.data.ptr
        return collections.OrderedDict(
            foot_adc=self.adc_counts.copy(),
            foot_volts=self.adc_volts.copy(),
            imu=self.imu_values.copy(),
            joint_pos=d.qpos[self.qadr].copy(),
            joint_vel=d.qvel[self.vadr].copy(),
            ctrl=d.ctrl.copy(),
        )

    def observation_spec(self, physics):
        adc = self.config.adc
        imu = self.imu.config
        n = len(self.qadr)
        inf = np.full(n, np.inf)
        return collections.OrderedDict(
            foot_adc=specs.BoundedArray(
                (2,), np.int64, 0, adc.levels - 1, name="foot_adc"
            ),
            foot_volts=specs.BoundedArray(
                (2,), np.float64, 0.0, (adc.levels - 1) * adc.lsb, "foot_volts"
            ),
            imu=specs.BoundedArray(
                (6,),
                np.float64,
                -np.repeat([imu.gyro_range, imu.accel_range], 3),
                np.repeat([imu.gyro_range, imu.accel_range], 3),
                name="imu",
            ),
            joint_pos=specs.BoundedArray(
                (n,), np.float64, -math.pi, math.pi, name="joint_pos"
            ),
            joint_vel=specs.BoundedArray((n,), np.float64, -inf, inf, name="joint_vel"),
            ctrl=specs.BoundedArray(
                (n,), np.float64, self.ctrl_lo, self.ctrl_hi, name="ctrl"
            ),
        )


class WalkEnv(control.Environment):
    """`walk` as a dm_env.Environment: dm_control's Environment with the
    episode's seed in reset(seed=n) (then n + 1, ...), and what a user of
    the robot asks of it (control period, fell, torso position)."""

    def __init__(self, physics: WalkPhysics, task: Walk):
        nstep = round(task.period / physics.model.opt.timestep)
        # no time limit here: the task ends the episode at its step_limit
        super().__init__(physics, task, n_sub_steps=nstep, legacy_step=False)
        self.control_period = nstep * physics.model.opt.timestep

    @property
    def step_limit(self) -> int:
        """Control ticks in an episode (duration / control period)."""
        return self.task.step_limit

    @property
    def config(self) -> WalkConfig:
        return self.task.config

    @property
    def episode_seed(self) -> int | None:
        return self.task.episode_seed

    @property
    def fell(self) -> bool:
        return self.task.fell

    @property
    def diverged(self) -> bool:
        return self.physics.diverged

    @property
    def torso_pos(self) -> np.ndarray:
        return self.physics.data.ptr.xpos[self.task.torso].copy()

    def reset(self, seed: int | None = None) -> dm_env.TimeStep:
        if seed is not None:
            if not isinstance(seed, int | np.integer) or isinstance(seed, bool):
                raise _bad("seed", seed, "an integer")
            self.task.next_seed = int(seed)
        return super().reset()


def walk(config: WalkConfig, seed: int = 0) -> WalkEnv:
    """The `walk` environment for a WalkConfig, first episode seeded by seed."""
    terrain = _episode_terrain(config, seed)
    model = _build(config, terrain)
    physics = WalkPhysics.from_model(wrapper.MjModel(model))
    task = Walk(config, seed)
    task.index(physics.model.ptr, terrain)
    return WalkEnv(physics, task)


# the environments by name, as dm_control's suite registers its tasks
ENVIRONMENTS: dict[str, tuple[type, Any]] = {"walk": (WalkConfig, walk)}
ENV_NAMES = tuple(ENVIRONMENTS)


def load(name: str = "walk", terrain: Any = "smooth-hard", seed: int = 0, **overrides):
    """A dm_env.Environment: `name` in ENV_NAMES on `terrain` (preset name,
    .toml path or Terrain), first episode seeded by `seed`; overrides are the
    environment's config fields (WalkConfig). Bad arguments raise
    EnvConfigError."""
    if name not in ENVIRONMENTS:
        raise EnvConfigError(
            f"environment {name!r} is unknown: must be one of {ENV_NAMES}"
        )
    if not isinstance(seed, int | np.integer) or isinstance(seed, bool):
        raise _bad("seed", seed, "an integer")
    cls, make_env = ENVIRONMENTS[name]
    allowed = [f.name for f in dataclasses.fields(cls) if f.name != "terrain"]
    unknown = sorted(set(overrides) - set(allowed))
    if unknown:
        raise EnvConfigError(
            f"unknown override(s) {unknown}: allowed are {sorted(allowed)}"
        )
    return make_env(cls(terrain=terrain, **overrides), seed=int(seed))


__all__ = [
    "ACTION_SPACES",
    "ENV_NAMES",
    "OBSERVATIONS",
    "PRIMITIVE_COLUMNS",
    "PRIMITIVE_MAX",
    "PRIMITIVE_MIN",
    "PRIMITIVE_NAMES",
    "ControllerPolicy",
    "EnvConfigError",
    "RandomPolicy",
    "Walk",
    "WalkConfig",
    "WalkEnv",
    "WalkPhysics",
    "load",
    "primitive_targets",
    "run_episode",
    "walk",
]
