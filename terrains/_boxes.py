"""Terrains made of boxes: flat ground, steps, obstacles and a slope."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from khr3hv.fields import Limit, TupleOf, field, limit

from ._base import PLATE_THICKNESS, Terrain


@dataclass(kw_only=True)
class Flat(Terrain):
    """A flat ground with its surface at z = 0."""

    kind: ClassVar[str] = "flat"


@dataclass(kw_only=True)
class Steps(Terrain):
    """Flat ground, then `count` steps of rise `height` [m] (negative: down)
    and tread `run` [m] from x = start_x; the last step extends to the end."""

    kind: ClassVar[str] = "steps"
    height: float = field(
        0.01,
        Limit(float, -0.1, 0.1, unit="m", help="rise of a step, not 0 (< 0: down)"),
    )
    run: float = field(0.1, Limit(float, 0.01, 10.0, unit="m", help="tread of a step"))
    count: int = field(3, Limit(int, 1, 100, help="steps"))
    start_x: float = field(
        0.15, Limit(float, unit="m", help="x of the first step (all inside extent)")
    )

    def validate(self) -> None:
        if self.height == 0:
            words = f"{limit(Steps, 'height').words()}, not 0"
            raise self._out_of_range("height", self.height, words)
        x0, x1 = self._xrange()
        if not (x0 < self.start_x and self.start_x + self.count * self.run < x1):
            raise self._out_of_range(
                "start_x",
                self.start_x,
                f"such that all steps lie inside x in ({x0:g}, {x1:g}) m",
            )

    def boxes(self):
        x0, x1 = self._xrange()
        out = [self._base_box(x0, self.start_x)]
        lo = min(0.0, self.count * self.height)
        for i in range(self.count):
            a = self.start_x + i * self.run
            b = x1 if i == self.count - 1 else a + self.run
            top = (i + 1) * self.height
            c = np.array([(a + b) / 2, self.center[1], 0.0])
            bottom = lo - PLATE_THICKNESS
            c[2] = (top + bottom) / 2
            h = np.array([(b - a) / 2, self.extent[1] / 2, (top - bottom) / 2])
            out.append((c, h, 0.0))
        return out


def _span(what: str) -> TupleOf:
    """(min, max) of a box dimension [m]."""
    edge = [
        Limit(float, 0.0, 0.5, lo_open=True, unit="m", help=e) for e in ("min", "max")
    ]
    return TupleOf(items=tuple(edge), unit="m", help=f"{what} (min, max)")


@dataclass(kw_only=True)
class Obstacles(Terrain):
    """Flat ground with `count` random boxes: edge lengths in `size` [m],
    heights in `height` [m], none within `clear_radius` [m] of the origin."""

    kind: ClassVar[str] = "obstacles"
    seeded: ClassVar[bool] = True
    count: int = field(20, Limit(int, 0, 1000, help="boxes"))
    size: tuple[float, float] = field((0.02, 0.06), _span("edge lengths"))
    height: tuple[float, float] = field((0.002, 0.008), _span("heights"))
    clear_radius: float = field(
        0.1,
        Limit(float, 0.0, None, unit="m", help="no box this near the origin"),
    )

    def validate(self) -> None:
        for name in ("size", "height"):
            a, b = getattr(self, name)
            if a > b:
                raise self._out_of_range(
                    name, (a, b), "(min, max) with 0 < min <= max <= 0.5 m"
                )
        if not self.clear_radius < min(self.extent) / 2:
            raise self._out_of_range(
                "clear_radius",
                self.clear_radius,
                f"in [0, {min(self.extent) / 2:g}) m",
            )

    def boxes(self):
        out = super().boxes()
        rng = np.random.default_rng(self.seed)
        x0, x1 = self._xrange()
        y0 = self.center[1] - self.extent[1] / 2
        y1 = y0 + self.extent[1]
        placed = 0
        for _ in range(100 * max(self.count, 1)):
            if placed == self.count:
                break
            sx, sy = rng.uniform(*self.size, size=2)
            hz = rng.uniform(*self.height)
            px = rng.uniform(x0 + sx / 2, x1 - sx / 2)
            py = rng.uniform(y0 + sy / 2, y1 - sy / 2)
            if math.hypot(px, py) - math.hypot(sx, sy) / 2 < self.clear_radius:
                continue
            out.append((np.array([px, py, hz / 2]), np.array([sx, sy, hz]) / 2, 0.0))
            placed += 1
        return out


@dataclass(kw_only=True)
class Slope(Terrain):
    """Flat ground up to start_x, then an incline of `angle` [rad] rising
    along +x (negative: falling)."""

    kind: ClassVar[str] = "slope"
    angle: float = field(
        math.radians(5.0),
        Limit(float, -0.5, 0.5, unit="rad", help="incline along +x (< 0: falling)"),
    )
    start_x: float = field(
        0.15, Limit(float, unit="m", help="x where the incline starts")
    )

    def validate(self) -> None:
        x0, x1 = self._xrange()
        if not (x0 < self.start_x < x1):
            raise self._out_of_range("start_x", self.start_x, f"in ({x0:g}, {x1:g}) m")

    def boxes(self):
        x0, x1 = self._xrange()
        length = (x1 - self.start_x) / math.cos(self.angle)
        t = PLATE_THICKNESS / 2
        u = np.array([math.cos(self.angle), 0.0, math.sin(self.angle)])
        n = np.array([-math.sin(self.angle), 0.0, math.cos(self.angle)])
        c = np.array([self.start_x, self.center[1], 0.0]) + u * length / 2 - n * t
        h = np.array([length / 2, self.extent[1] / 2, t])
        return [self._base_box(x0, self.start_x), (c, h, self.angle)]
