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
from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np

from khr3hv import controllers, episode, robot, scene, terrains
from khr3hv.mcu import MCU, ADCConfig
from khr3hv.sensor import DEFAULT_PRESET, PRESETS

ENV_NAMES = ("walk",)
ACTION_SPACES = ("servo", "primitive")
OBSERVATIONS = ("foot_adc", "foot_volts", "joint_pos", "joint_vel", "ctrl")

# Reduced action space: the posture parameters of Table II's leg-motion
# primitive (controllers._gait): weight-shift roll [rad], each foot's x
# relative to its hip [m], each foot's lift [m].
PRIMITIVE_NAMES = ("roll", "x_left", "x_right", "lift_left", "lift_right")
PRIMITIVE_MIN = np.array([-controllers.ANKLE_ROLL_MAX, -0.05, -0.05, 0.0, 0.0])
PRIMITIVE_MAX = np.array([controllers.ANKLE_ROLL_MAX, 0.05, 0.05, 0.04, 0.04])


_PRIMITIVE_COLS = [controllers.POSTURE_COLUMNS[n] for n in PRIMITIVE_NAMES]


def primitive_targets(action: np.ndarray) -> np.ndarray:
    """Servo targets (17,) [rad] from the 5 posture parameters
    (PRIMITIVE_NAMES), by the controllers' leg IK at the stable bend."""
    params = np.zeros((1, controllers.NPARAM))
    params[0, _PRIMITIVE_COLS] = action
    return controllers.targets(params, robot.STABLE_BEND)[0]


class EnvConfigError(ValueError):
    """A bad argument to load(): unknown environment, terrain or override,
    or an override out of its range."""


def _bad(name: str, value: Any, allowed: str) -> EnvConfigError:
    return EnvConfigError(f"{name} = {value!r} is out of range: must be {allowed}")


@dataclass(kw_only=True, frozen=True)
class WalkConfig:
    """The `walk` task. Scenario fields mean what they mean in
    khr3hv.episode.EpisodeConfig (time_limit is its duration):

    terrain: preset name, .toml path or Terrain; sensor preset; pads;
      adc (ADCConfig or a dict of its fields; its period is the control
      period); vary_terrain_seed; perturb_xy [m], perturb_yaw [rad].
    action_space: "servo" (17 targets [rad]) or "primitive" (5 posture
      parameters of the Table II primitive, PRIMITIVE_NAMES).
    Reward per control tick: progress_weight * torso dx [m]
      - energy_weight * actuator work [J] - fall_penalty on the fall tick.
    terminate_on_fall: end the episode (discount 0) at a fall.
    """

    terrain: Any = "smooth-hard"
    sensor: str = DEFAULT_PRESET
    pads: str = "single"
    adc: ADCConfig = field(default_factory=ADCConfig)
    time_limit: float = 10.0
    vary_terrain_seed: bool = True
    perturb_xy: float = 0.002
    perturb_yaw: float = 0.02
    action_space: str = "servo"
    progress_weight: float = 100.0
    energy_weight: float = 0.1
    fall_penalty: float = 1.0
    terminate_on_fall: bool = True

    def __post_init__(self) -> None:
        try:
            object.__setattr__(self, "terrain", terrains.get(self.terrain))
        except (ValueError, TypeError, OSError) as e:
            raise EnvConfigError(f"terrain = {self.terrain!r}: {e}") from None
        if self.sensor not in PRESETS:
            raise _bad("sensor", self.sensor, f"one of {sorted(PRESETS)}")
        if self.pads not in robot.PAD_LAYOUTS:
            raise _bad("pads", self.pads, f"one of {robot.PAD_LAYOUTS}")
        if isinstance(self.adc, dict):
            try:
                object.__setattr__(self, "adc", ADCConfig(**self.adc))
            except (TypeError, ValueError) as e:
                raise EnvConfigError(f"adc: {e}") from None
        if not isinstance(self.adc, ADCConfig):
            raise _bad("adc", self.adc, "an ADCConfig or a dict of its fields")
        if self.action_space not in ACTION_SPACES:
            raise _bad("action_space", self.action_space, f"one of {ACTION_SPACES}")
        ranges = {
            "time_limit": (self.adc.period, 3600.0),
            "perturb_xy": (0.0, 0.05),
            "perturb_yaw": (0.0, math.pi),
            "progress_weight": (0.0, math.inf),
            "energy_weight": (0.0, math.inf),
            "fall_penalty": (0.0, math.inf),
        }
        for name, (lo, hi) in ranges.items():
            v = getattr(self, name)
            ok = isinstance(v, int | float) and not isinstance(v, bool)
            if not (ok and math.isfinite(v) and lo <= v <= hi):
                raise _bad(name, v, f"a finite number in [{lo}, {hi}]")
        for name in ("vary_terrain_seed", "terminate_on_fall"):
            if not isinstance(getattr(self, name), bool):
                raise _bad(name, getattr(self, name), "True or False")

    def episode_config(self, controller: str = "table2", **changes):
        """The khr3hv.episode.EpisodeConfig of the same scenario."""
        return episode.EpisodeConfig(
            terrain=self.terrain,
            controller=controller,
            adc=self.adc,
            duration=self.time_limit,
            sensor=self.sensor,
            pads=self.pads,
            vary_terrain_seed=self.vary_terrain_seed,
            perturb_xy=self.perturb_xy,
            perturb_yaw=self.perturb_yaw,
            **changes,
        )


def _import_dm_control():
    # dm_control probes for an OpenGL backend at import; without a display
    # GLFW warns, which is harmless until something renders.
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*DISPLAY environment variable")
        from dm_control import mujoco as dm_mujoco
        from dm_control.mujoco import wrapper
        from dm_control.rl import control
    return dm_mujoco, wrapper, control


def _episode_terrain(config: WalkConfig, seed: int):
    t = config.terrain
    return terrains.replace(t, seed=int(seed)) if config.vary_terrain_seed else t


def _build(config: WalkConfig, terrain) -> mujoco.MjModel:
    return scene.build_model(terrain=terrain, sensor=config.sensor, pads=config.pads)


def _walk_task_class():
    _, _, control = _import_dm_control()
    from dm_env import specs

    class WalkTask(control.Task):
        """Observations, actions, reward and termination of `walk`; the
        episode's initial state, MCU and fall bookkeeping."""

        def __init__(self, config: WalkConfig, model: mujoco.MjModel):
            self.config = config
            self.nstep = round(config.adc.period / model.opt.timestep)
            self.period = self.nstep * model.opt.timestep
            self.mcu = MCU(config.adc, nsim=1, nchannel=2, seed=0)
            self._index(model)

        def _index(self, model):
            self.torso = model.body(robot.TORSO_BODY).id
            self.root = int(model.joint(robot.ROOT_JOINT).qposadr[0])
            jnt = model.actuator_trnid[:, 0]
            self.qadr = model.jnt_qposadr[jnt].copy()
            self.vadr = model.jnt_dofadr[jnt].copy()
            self.ctrl_lo = model.actuator_ctrlrange[:, 0].copy()
            self.ctrl_hi = model.actuator_ctrlrange[:, 1].copy()
            self.sadr = episode.sensor_slices(model, self.config.pads)
            self.key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "stable")

        # -- episode ---------------------------------------------------------

        def begin(self, physics, seed: int) -> None:
            """Initial state as khr3hv.episode.run's: keyframe `stable`, the
            seed's torso offset and heading, mj_forward with actuation."""
            m, d = physics.model.ptr, physics.data.ptr
            c = self.config
            mujoco.mj_resetDataKeyframe(m, d, self.key)
            episode.perturb_root(d.qpos, self.root, seed, c)
            mujoco.mj_forward(m, d)
            self.mcu.seeds = [int(seed)]
            self.mcu.reset()
            self.fell = False
            self.diverged = False
            self.energy = 0.0
            self.x = float(d.xpos[self.torso, 0])
            self.x_start = self.x
            self.x_prev = self.x
            self._sample(d)

        def _sample(self, d) -> None:
            _, v = episode.foot_readings(d.sensordata, self.sadr)
            counts, volts = self.mcu.read(v[None])
            self.adc_counts, self.adc_volts = counts[0], volts[0]

        def substeps(self, physics) -> None:
            """nstep mj_steps, adding the actuators' work |force * velocity| dt."""
            m, d = physics.model.ptr, physics.data.ptr
            dt = m.opt.timestep
            for _ in range(self.nstep):
                mujoco.mj_step(m, d)
                if any(d.warning[w].number > 0 for w in episode.UNSTABLE_WARNINGS):
                    self.diverged = True
                    return
                self.energy += dt * float(
                    np.abs(d.actuator_force * d.actuator_velocity).sum()
                )

        def _is_fall(self, d) -> bool:
            return bool(episode.is_fall(d.xpos[self.torso, 2], d.xmat[self.torso, 8]))

        # -- control.Task ----------------------------------------------------

        def initialize_episode(self, physics) -> None:
            # reset() calls begin() directly: the default reset path would
            # forward with actuation disabled, unlike episode.run.
            raise RuntimeError("WalkEnv.reset() initialises episodes")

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
            physics.data.ptr.ctrl[:] = self.to_ctrl(action)
            self.energy = 0.0
            self.x_prev = self.x

        def after_step(self, physics) -> None:
            d = physics.data.ptr
            self.x = float(d.xpos[self.torso, 0])
            self._sample(d)
            self.fell_now = not self.fell and self._is_fall(d)
            self.fell |= self.fell_now

        def get_reward(self, physics) -> float:
            c = self.config
            r = c.progress_weight * (self.x - self.x_prev)
            r -= c.energy_weight * self.energy
            if self.fell_now:
                r -= c.fall_penalty
            return float(r)

        def get_termination(self, physics):
            if self.diverged or (self.fell and self.config.terminate_on_fall):
                return 0.0
            return None

        def get_observation(self, physics):
            d = physics.data.ptr
            return collections.OrderedDict(
                foot_adc=self.adc_counts.copy(),
                foot_volts=self.adc_volts.copy(),
                joint_pos=d.qpos[self.qadr].copy(),
                joint_vel=d.qvel[self.vadr].copy(),
                ctrl=d.ctrl.copy(),
            )

        def observation_spec(self, physics):
            adc = self.config.adc
            n = len(self.qadr)
            inf = np.full(n, np.inf)
            return collections.OrderedDict(
                foot_adc=specs.BoundedArray(
                    (2,), np.int64, 0, adc.levels - 1, name="foot_adc"
                ),
                foot_volts=specs.BoundedArray(
                    (2,), np.float64, 0.0, (adc.levels - 1) * adc.lsb, "foot_volts"
                ),
                joint_pos=specs.BoundedArray(
                    (n,), np.float64, -math.pi, math.pi, name="joint_pos"
                ),
                joint_vel=specs.BoundedArray(
                    (n,), np.float64, -inf, inf, name="joint_vel"
                ),
                ctrl=specs.BoundedArray(
                    (n,), np.float64, self.ctrl_lo, self.ctrl_hi, name="ctrl"
                ),
            )

    return WalkTask


def _walk_env_class():
    _, wrapper, control = _import_dm_control()
    import dm_env

    class WalkEnv(control.Environment):
        """`walk` as a dm_env.Environment. Episode i after load(seed=s) uses
        seed s + i; reset(seed=n) starts one with seed n (then n + 1, ...)."""

        def __init__(self, config: WalkConfig, seed: int, physics, task):
            self.config = config
            self.seed = int(seed)
            super().__init__(physics, task, n_sub_steps=task.nstep, legacy_step=False)
            # a step count, not time / period (whose float quotient may round up)
            self._step_limit = round(config.time_limit / task.period)
            self._next_seed = self.seed
            self.episode_seed: int | None = None
            self._terrain_meta = None

        @property
        def control_period(self) -> float:
            return self._task.period

        @property
        def step_limit(self) -> int:
            return self._step_limit

        @property
        def fell(self) -> bool:
            return bool(getattr(self._task, "fell", False))

        @property
        def diverged(self) -> bool:
            return bool(getattr(self._task, "diverged", False))

        @property
        def torso_pos(self) -> np.ndarray:
            return self._physics.data.ptr.xpos[self._task.torso].copy()

        def reset(self, seed: int | None = None) -> dm_env.TimeStep:
            if seed is not None:
                if not isinstance(seed, int | np.integer) or isinstance(seed, bool):
                    raise _bad("seed", seed, "an integer")
                self._next_seed = int(seed)
            s = self._next_seed
            self._next_seed += 1
            t = _episode_terrain(self.config, s)
            meta = t.metadata()
            if meta != self._terrain_meta:
                if self._terrain_meta is not None:
                    self._physics._reload_from_model(
                        wrapper.MjModel(_build(self.config, t))
                    )
                    self._task._index(self._physics.model.ptr)
                self._terrain_meta = meta
            self.episode_seed = s
            self._reset_next_step = False
            self._step_count = 0
            self._task.begin(self._physics, s)
            obs = self._task.get_observation(self._physics)
            return dm_env.restart(obs)

        def step(self, action) -> dm_env.TimeStep:
            if self._reset_next_step:
                return self.reset()
            task, physics = self._task, self._physics
            task.before_step(action, physics)
            task.substeps(physics)
            task.after_step(physics)
            reward = task.get_reward(physics)
            obs = task.get_observation(physics)
            self._step_count += 1
            discount = task.get_termination(physics)
            if discount is None and self._step_count >= self._step_limit:
                discount = 1.0
            if discount is not None:
                self._reset_next_step = True
                return dm_env.TimeStep(dm_env.StepType.LAST, reward, discount, obs)
            return dm_env.transition(reward, obs)

    return WalkEnv


_FIELDS = tuple(f.name for f in dataclasses.fields(WalkConfig) if f.name != "terrain")


def load(name: str = "walk", terrain: Any = "smooth-hard", seed: int = 0, **overrides):
    """A dm_env.Environment: `name` in ENV_NAMES on `terrain` (preset name,
    .toml path or Terrain), first episode seeded by `seed`; overrides are
    WalkConfig fields. Bad arguments raise EnvConfigError."""
    if name not in ENV_NAMES:
        raise EnvConfigError(
            f"environment {name!r} is unknown: must be one of {ENV_NAMES}"
        )
    if not isinstance(seed, int | np.integer) or isinstance(seed, bool):
        raise _bad("seed", seed, "an integer")
    unknown = sorted(set(overrides) - set(_FIELDS))
    if unknown:
        raise EnvConfigError(
            f"unknown override(s) {unknown}: allowed are {sorted(_FIELDS)}"
        )
    config = WalkConfig(terrain=terrain, **overrides)
    return make(config, seed=int(seed))


def make(config: WalkConfig, seed: int = 0):
    """The `walk` environment for a WalkConfig."""
    dm_mujoco, wrapper, _ = _import_dm_control()
    model = _build(config, _episode_terrain(config, seed))
    dt = model.opt.timestep
    nstep = round(config.adc.period / dt)
    if nstep < 1 or abs(nstep * dt - config.adc.period) > 1e-9:
        raise _bad(
            "adc.period", config.adc.period, f"a multiple of the timestep {dt} s"
        )
    physics = dm_mujoco.Physics.from_model(wrapper.MjModel(model))
    task = _walk_task_class()(config, model)
    env = _walk_env_class()(config, seed, physics, task)
    env._terrain_meta = _episode_terrain(config, seed).metadata()
    return env


class ControllerPolicy:
    """A registered controller (default `table2`) as a dm_env policy:
    policy(timestep) -> action. It sees the ADC volts of the observation and
    its own clock (ticks since the episode's first step)."""

    def __init__(self, env, controller: str = "table2", config=None, **overrides):
        self.env = env
        self.ctl = controllers.make(controller, 1, config, **overrides)
        self.period = env.control_period
        self.primitive = env.config.action_space == "primitive"
        cfg = self.ctl.config
        if self.primitive and (
            getattr(cfg, "bend", None) != robot.STABLE_BEND
            or getattr(cfg, "crouch", 0.0) != 0.0
        ):
            raise EnvConfigError(
                "the primitive action space has bend = robot.STABLE_BEND and no "
                f"crouch; the controller has bend = {getattr(cfg, 'bend', None)!r}, "
                f"crouch = {getattr(cfg, 'crouch', 0.0)!r}"
            )
        self.k = 0

    def __call__(self, timestep) -> np.ndarray:
        if timestep.first():
            self.ctl.reset()
            self.k = 0
        v = np.asarray(timestep.observation["foot_volts"], float)[None]
        ctrl = self.ctl.step(v, self.k * self.period)
        self.k += 1
        if self.primitive:
            return self.ctl.params[0, _PRIMITIVE_COLS].copy()
        return ctrl[0]


class RandomPolicy:
    """Uniform actions within the action spec, from its own seed."""

    def __init__(self, env, seed: int = 0):
        self.spec = env.action_spec()
        self.rng = np.random.default_rng(seed)

    def __call__(self, timestep) -> np.ndarray:
        return self.rng.uniform(self.spec.minimum, self.spec.maximum)


def run_episode(env, policy, seed: int | None = None) -> dict:
    """One episode: its return, ticks, forward progress [m] and whether the
    robot fell."""
    ts = env.reset(seed=seed)
    x0 = env.torso_pos[0]
    ret, n = 0.0, 0
    while not ts.last():
        ts = env.step(policy(ts))
        ret += ts.reward
        n += 1
    return {
        "seed": env.episode_seed,
        "return": ret,
        "ticks": n,
        "distance_m": float(env.torso_pos[0] - x0),
        "fell": env.fell,
        "diverged": env.diverged,
    }


__all__ = [
    "ACTION_SPACES",
    "ENV_NAMES",
    "OBSERVATIONS",
    "PRIMITIVE_MAX",
    "PRIMITIVE_MIN",
    "PRIMITIVE_NAMES",
    "ControllerPolicy",
    "EnvConfigError",
    "RandomPolicy",
    "WalkConfig",
    "load",
    "make",
    "primitive_targets",
    "run_episode",
]
