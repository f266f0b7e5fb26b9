"""Builds the KHR-3HV scene (robot + ground + foot sensors) as an MjSpec.

The robot comes from assets/mjcf/khr3hv/scene.xml. The ground is scene.xml's
flat floor, or whatever a terrain object adds; the foot sensors carry the
chosen FlexiForce parameters, with one pad per foot or four.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Protocol

import mujoco

from khr3hv import robot
from khr3hv._native import plugin_library
from khr3hv.paths import ROBOT_DIR
from khr3hv.sensor import DEFAULT_PRESET, SensorParams, add_flexiforce, preset

SCENE_XML = ROBOT_DIR / "scene.xml"
ROBOT_XML = ROBOT_DIR / "khr3hv.xml"
FLOOR_GEOM = "floor"
# both files name the sensor plugin: registered before anyone loads them
plugin_library()


class Terrain(Protocol):
    def add_to(self, spec: mujoco.MjSpec, feet: Sequence[str] = ()) -> None:
        """Add the ground (geoms, height fields, contact parameters) to
        spec.worldbody; a compliant ground springs the `feet` bodies."""


def _params(sensor: str | SensorParams) -> SensorParams:
    if isinstance(sensor, SensorParams):
        return sensor
    if isinstance(sensor, str):
        return preset(sensor)
    raise TypeError(
        f"sensor must be a preset name or SensorParams, got {type(sensor).__name__}"
    )


def _plugin(spec: mujoco.MjSpec, name: str) -> mujoco.MjsPlugin:
    # spec.plugin() does not find instances declared in XML by name
    for p in spec.plugins:
        if p.name == name:
            return p
    raise KeyError(f"no plugin instance {name!r} in the robot model")


def _quad_pads(spec: mujoco.MjSpec, side: str, params: SensorParams) -> None:
    """Replace a foot's single pad by four at the sole's corners."""
    name = f"{side}_foot_pad"
    pad_geom, pad_site = spec.geom(name), spec.site(name)
    centre, half = list(pad_geom.pos), pad_geom.size
    foot = spec.body(robot.SOLE_BODIES[side])
    # deleting the sensor also deletes its plugin instance
    spec.delete(spec.sensor(f"{side}_foot_pressure"))
    if any(p.name == f"{side}_foot_pressure_plugin" for p in spec.plugins):
        spec.delete(_plugin(spec, f"{side}_foot_pressure_plugin"))
    spec.delete(pad_site)
    spec.delete(pad_geom)
    default = spec.find_default("pad")
    hx, hy = (s / 2 for s in robot.QUAD_PAD_SIZE)
    margin = 0.0005  # the site overhangs its pad, as in khr3hv.xml
    outer = 1 if side == "left" else -1
    for pos in robot.QUAD_PADS:
        sx = 1 if pos.startswith("toe") else -1
        sy = outer if pos.endswith("outer") else -outer
        at = [centre[0] + sx * (half[0] - hx), centre[1] + sy * (half[1] - hy)]
        at.append(centre[2])
        foot.add_geom(
            default=default,
            name=f"{name}_{pos}",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            pos=at,
            size=[hx, hy, half[2]],
        )
        foot.add_site(
            default=default,
            name=f"{name}_{pos}",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            pos=at,
            size=[hx + margin, hy + margin, half[2] + 0.001],
        )
        add_flexiforce(
            spec,
            name=f"{side}_foot_pressure_{pos}",
            site=f"{name}_{pos}",
            params=params,
        )


def _sole_points(spec: mujoco.MjSpec, side: str) -> None:
    """Sphere points at the bottom of each pad of a foot: what a height field
    touches (robot.POINT_BIT); a grid per pad, inset by the radius."""
    sole = spec.body(robot.SOLE_BODIES[side])
    pads = [g for g in sole.geoms if g.name.startswith(f"{side}_foot_pad")]
    r = robot.SOLE_POINT_RADIUS
    for pad in pads:
        nx, ny = (
            robot.QUAD_POINTS if pad.name != f"{side}_foot_pad" else robot.SOLE_POINTS
        )
        c, h = list(pad.pos), list(pad.size)
        for i in range(nx):
            for j in range(ny):
                x = c[0] - h[0] + r + (2 * h[0] - 2 * r) * i / (nx - 1)
                y = c[1] - h[1] + r + (2 * h[1] - 2 * r) * j / (ny - 1)
                g = sole.add_geom(
                    name=f"{pad.name}_point_{i}_{j}",
                    type=mujoco.mjtGeom.mjGEOM_SPHERE,
                    size=[r, 0, 0],
                    pos=[x, y, c[2] - h[2] + r],
                )
                g.contype, g.conaffinity = robot.POINT_BIT, 0
                g.group, g.density = 3, 0.0
                g.friction = list(pad.friction)


def build_spec(
    *,
    terrain: Terrain | str | os.PathLike | None = None,
    sensor: str | SensorParams = DEFAULT_PRESET,
    pads: str = "single",
) -> mujoco.MjSpec:
    """The scene as an MjSpec: the robot, `terrain` (a Terrain, a preset name
    or .toml path as khr3hv.terrains.get takes; None: the flat floor of
    scene.xml) and one FlexiForce sensor per pad with the `sensor` preset or
    parameters. `pads` is "single" (sensors left/right_foot_pressure) or
    "quad" (left_foot_pressure_toe_inner, ...; robot.sensor_names)."""
    if pads not in robot.PAD_LAYOUTS:
        raise ValueError(f"pads is {pads!r}; allowed: {robot.PAD_LAYOUTS}")
    params = _params(sensor)
    if isinstance(terrain, (str, os.PathLike)):
        from khr3hv import terrains

        terrain = terrains.get(terrain)
    spec = mujoco.MjSpec.from_file(str(SCENE_XML))
    if pads == "single":
        for side in robot.SIDES:
            _plugin(spec, f"{side}_foot_pressure_plugin").config = params.config()
    else:
        for side in robot.SIDES:
            _quad_pads(spec, side, params)
    for side in robot.SIDES:
        _sole_points(spec, side)
    if terrain is not None:
        spec.delete(spec.geom(FLOOR_GEOM))
        terrain.add_to(spec, feet=list(robot.SOLE_BODIES.values()))
    return spec


def build_model(
    *,
    terrain: Terrain | str | os.PathLike | None = None,
    sensor: str | SensorParams = DEFAULT_PRESET,
    pads: str = "single",
) -> mujoco.MjModel:
    """build_spec(...) compiled."""
    return build_spec(terrain=terrain, sensor=sensor, pads=pads).compile()
