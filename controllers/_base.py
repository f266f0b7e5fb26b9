"""Controller interface and registry.

A controller maps a batch of ADC samples (nsim, nfoot) [V], the torso IMU's
samples (nsim, 6) and the time [s] to a batch of servo targets (nsim, nu)
[rad] in actuator order. It sees nothing else: no contacts, no body pose
(the paper's robot had only its two foot sensors and its own commanded
targets; the IMU is read only by the balance layer).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any, Protocol, runtime_checkable

import numpy as np

from khr3hv import plugins as _plugins


@runtime_checkable
class Controller(Protocol):
    nsim: int
    config: Any

    def reset(self) -> np.ndarray:
        """Back to the initial state; returns the first targets (nsim, nu)."""

    def step(
        self, v_adc: np.ndarray, t: float, imu: np.ndarray | None = None
    ) -> np.ndarray:
        """Targets (nsim, nu) [rad] from sampled foot voltages (nsim, 2) [V]
        (left, right) at time t [s], and the sampled torso IMU (nsim, 6):
        gyro [rad/s] and accelerometer [m/s^2] (khr3hv.imu)."""

    def state(self) -> dict[str, np.ndarray]:
        """Internal state for logging: arrays shaped (nsim, ...)."""


_REGISTRY: dict[str, tuple[type, type]] = {}
_PLUGINS: list[_plugins.Plugin] | None = None  # entry points, checked


def register(name: str, config_cls: type) -> Callable[[type], type]:
    """Class decorator: register a controller class under `name` with its
    config dataclass (a frozen kw_only dataclass of its fields in SI)."""

    def deco(cls: type) -> type:
        if name in _REGISTRY:
            owner = _REGISTRY[name][0].__module__
            raise ValueError(f"controller {name!r} is already registered by {owner}")
        if not (isinstance(config_cls, type) and dataclasses.is_dataclass(config_cls)):
            raise TypeError(f"controller {name!r}: its config must be a dataclass")
        _REGISTRY[name] = (cls, config_cls)
        cls.name = name
        return cls

    return deco


def plugins() -> list[_plugins.Plugin]:
    """The controllers other packages declare (entry points
    `khr3hv.controllers`), loaded once; each checked to have registered its
    entry point's name with the class it names."""
    global _PLUGINS
    if _PLUGINS is None:
        _PLUGINS = []  # a plugin's module that looks a name up meanwhile
        _PLUGINS = _plugins.checked(
            "controllers",
            lambda name, obj: _REGISTRY.get(name, (None,))[0] is obj,
            "khr3hv.controllers.register(NAME, ConfigClass)",
        )
    return _PLUGINS


def forget_plugins() -> None:
    """Drop the plugins' registrations; the next lookup loads them again
    (tests that install an entry point)."""
    global _PLUGINS
    for p in _PLUGINS or []:
        if p.error is None:
            _REGISTRY.pop(p.name, None)
    _PLUGINS = None
    _plugins.reload()


def names() -> list[str]:
    plugins()
    return sorted(_REGISTRY)


def config_class(name: str) -> type:
    return _lookup(name)[1]


def controller_class(name: str) -> type:
    return _lookup(name)[0]


def broken(name: str) -> _plugins.Plugin | None:
    """The plugin that should have registered `name` and could not."""
    return next((p for p in plugins() if p.name == name and p.error), None)


def why_not(name: str) -> str:
    """Why `name` names no controller: a broken plugin's one line, or the
    names allowed."""
    p = broken(name)
    return p.message() if p else f"unknown controller {name!r}; allowed: {names()}"


def _lookup(name: str) -> tuple[type, type]:
    plugins()
    try:
        return _REGISTRY[name]
    except KeyError:
        error = _plugins.PluginError if broken(name) else ValueError
        raise error(why_not(name)) from None


def make_config(name: str, config: Any = None, **overrides) -> Any:
    """The controller's config: `config` (a config instance, a dict of fields
    or None for defaults) with `overrides` applied."""
    cfg_cls = config_class(name)
    if config is None:
        config = cfg_cls()
    elif isinstance(config, dict):
        config = cfg_cls(**config)
    elif not isinstance(config, cfg_cls):
        raise TypeError(
            f"config for {name!r} must be {cfg_cls.__name__}, a dict or None; "
            f"got {type(config).__name__}"
        )
    return dataclasses.replace(config, **overrides) if overrides else config


def make(name: str, nsim: int, config: Any = None, **overrides) -> Controller:
    """A registered controller for a batch of nsim simulations."""
    cls, _ = _lookup(name)
    return cls(nsim=nsim, config=make_config(name, config, **overrides))
