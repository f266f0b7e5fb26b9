"""Policies for the environments (khr3hv.envs): a registered controller or
uniform random actions, policy(timestep) -> action, and one episode run."""

from __future__ import annotations

import numpy as np

from khr3hv import controllers, robot
from khr3hv.spaces import PRIMITIVE_COLUMNS, EnvConfigError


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
        obs = timestep.observation
        v = np.asarray(obs["foot_volts"], float)[None]
        ctrl = self.ctl.step(v, self.k * self.period, np.asarray(obs["imu"])[None])
        self.k += 1
        if self.primitive:
            return self.ctl.params[0, PRIMITIVE_COLUMNS].copy()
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


__all__ = ["ControllerPolicy", "RandomPolicy", "run_episode"]
