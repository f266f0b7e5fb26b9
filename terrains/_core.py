"""Terrain configs: geometry, compliance and friction of the ground.

Compliance is a real spring. MuJoCo's soft contact gives, at rest, a contact
force f = solref_stiffness * r / ((1 - d) * w) with w the contacting body's
inverse weight (body_invweight0): the ground alone cannot make that N/m (see
docs/terrains.md). So a compliant ground's spring travels with what stands on
it: each foot's sole (a body of its own, named by the scene builder) gets a
slide joint along its normal with stiffness k_g, damping b and the ground
mass m_g as the joint's inertia; the ground geometry itself is rigid. A foot
sinks m g / k_g wherever it stands, and each foot has its own k_g (the
paper's Fig. 2b: ground mass m_g on spring k_g, under each foot).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import mujoco
import numpy as np

# Stiff, well-damped contact between a body and the ground geoms: its
# penetration is ~1 um for the robot, so the plate spring sets the sinkage.
CONTACT_SOLREF = (0.002, 1.0)
CONTACT_SOLIMP = (0.99, 0.999, 0.001, 0.5, 2.0)
# Height fields meet the soles' sphere points: at 5 ms these settled into an
# 11 ms limit cycle on the soft presets (damping b = k/10), at 7 and 10 ms
# they stand still with 0.5-1 um penetration (docs/terrains.md).
HFIELD_SOLREF = (0.01, 1.0)
# Contact dimension on height fields: 3 (sliding friction only). The sole
# points' spread gives the foot its torsional and rolling resistance; per
# point they doubled the constraint rows (docs/performance.md)
HFIELD_CONDIM = 3
# Which robot geoms meet which ground (contype bits of the robot's geoms):
# 1 every robot geom, 2 the soles' sphere points, 4 the foot pads.
BOX_AFFINITY = 1 | 4  # flat pieces: the pads, not the points
HFIELD_AFFINITY = 1 | 2  # height fields: the points, not the pads
GROUND_PRIORITY = 1
# Timestep the plate mass is sized for (implicitfast treats damping
# implicitly, the spring explicitly: keep omega * dt <= 1/sqrt(2)).
DESIGN_TIMESTEP = 1e-3
MIN_PLATE_MASS = 0.1
# body mass of a sprung sole: its inertia along the spring is m_g (armature),
# so this only keeps the body valid; 10 mg neither weighs nor drags
SOLE_BODY_MASS = 1e-5
PLATE_THICKNESS = 0.02  # [m] of flat ground boxes below z = 0
PREFIX = "terrain_"


def _bad(cls: str, name: str, value: Any, allowed: str) -> ValueError:
    return ValueError(f"{cls}.{name} = {value!r} is out of range: must be {allowed}")


def _check_pair(cls: str, name: str, value: Any, positive: bool = True) -> tuple:
    try:
        a, b = (float(v) for v in value)
    except (TypeError, ValueError):
        raise _bad(cls, name, value, "a pair of numbers") from None
    if positive and not (a > 0 and b > 0):
        raise _bad(cls, name, value, "two numbers > 0")
    return (a, b)


@dataclass(kw_only=True)
class Terrain:
    """Fields common to all terrains (SI units).

    stiffness: k_g [N/m] under one foot; None for a rigid ground.
    damping: b [N s/m] under one foot.
    plate_mass: m_g [kg], the ground mass that moves with one foot's
      footprint; None sizes it for a 1 ms step.
    friction: (sliding, torsional [m], rolling [m]) coefficients.
    extent: (x, y) size [m] of the ground; center: its (x, y) centre [m].
    seed: random seed for generated geometry.
    """

    kind: ClassVar[str] = "terrain"
    seeded: ClassVar[bool] = False  # does the geometry depend on `seed`?
    stiffness: float | None = None
    damping: float = 0.0
    plate_mass: float | None = None
    friction: tuple[float, float, float] = (1.0, 0.005, 0.0001)
    extent: tuple[float, float] = (1.2, 0.6)
    center: tuple[float, float] = (0.3, 0.0)
    seed: int = 0

    def __post_init__(self) -> None:
        c = type(self).__name__
        if self.stiffness is not None:
            k = float(self.stiffness)
            if not (math.isfinite(k) and 10.0 <= k <= 1e6):
                raise _bad(c, "stiffness", self.stiffness, "in [10, 1e6] N/m or None")
            self.stiffness = k
        if not (math.isfinite(self.damping) and 0.0 <= self.damping <= 1e4):
            raise _bad(c, "damping", self.damping, "in [0, 1e4] N s/m")
        if self.plate_mass is not None and not (0.001 <= self.plate_mass <= 100):
            raise _bad(c, "plate_mass", self.plate_mass, "in [0.001, 100] kg or None")
        if self.stiffness is not None and self.plate_mass is not None:
            lo = self._min_plate_mass()
            if self.plate_mass < lo:
                raise _bad(
                    c,
                    "plate_mass",
                    self.plate_mass,
                    f">= max(5 * stiffness * dt^2, damping * dt / 2) = {lo:g} kg "
                    "(dt = 1 ms) for a stable contact",
                )
        try:
            fr = tuple(float(v) for v in self.friction)
        except (TypeError, ValueError):
            raise _bad(c, "friction", self.friction, "3 numbers") from None
        if len(fr) != 3 or not (
            0 < fr[0] <= 10 and 0 <= fr[1] <= 1 and 0 <= fr[2] <= 1
        ):
            raise _bad(
                c,
                "friction",
                self.friction,
                "(sliding in (0, 10], torsional in [0, 1] m, rolling in [0, 1] m)",
            )
        self.friction = fr
        self.extent = _check_pair(c, "extent", self.extent)
        self.center = _check_pair(c, "center", self.center, positive=False)
        if not isinstance(self.seed, int) or isinstance(self.seed, bool):
            raise _bad(c, "seed", self.seed, "an integer")
        self.validate()

    def validate(self) -> None:
        """Geometry fields; subclasses override."""

    # -- scene interface ---------------------------------------------------

    @property
    def compliant(self) -> bool:
        return self.stiffness is not None

    @property
    def effective_plate_mass(self) -> float:
        if self.plate_mass is not None:
            return self.plate_mass
        return max(MIN_PLATE_MASS, self._min_plate_mass())

    def _min_plate_mass(self) -> float:
        # lighter plates chatter under a resting body (measured, 1 ms step)
        dt = DESIGN_TIMESTEP
        return max(5.0 * self.stiffness * dt**2, 0.5 * self.damping * dt)

    def metadata(self) -> dict:
        """Kind, every field and the seed, as plain Python values."""
        out: dict[str, Any] = {"kind": self.kind}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            out[f.name] = list(v) if isinstance(v, tuple) else v
        if self.compliant:
            out["effective_plate_mass"] = self.effective_plate_mass
        return out

    def add_to(self, spec: mujoco.MjSpec, feet: Sequence[str] = ()) -> None:
        """Add the ground (geoms, height fields) to spec.worldbody. A
        compliant ground also springs each body named in `feet` (a jointless
        body holding the geoms that stand on the ground) on its own z axis."""
        feet = list(feet)
        if self.compliant and not feet:
            raise ValueError(
                f"{type(self).__name__}: a compliant ground needs the bodies that "
                "stand on it (feet=[...])"
            )
        _Builder(self, spec).build(feet if self.compliant else [])

    # -- geometry, in world coordinates; subclasses override ----------------

    def boxes(self) -> list[tuple[np.ndarray, np.ndarray, float]]:
        """(centre, half sizes, pitch [rad] about y) of each box."""
        return [self._base_box(*self._xrange())]

    def heights(self) -> tuple[np.ndarray, float] | None:
        """(heights (ny, nx) [m] over extent, vertical range [m]) or None."""
        return None

    def _xrange(self) -> tuple[float, float]:
        return (
            self.center[0] - self.extent[0] / 2,
            self.center[0] + self.extent[0] / 2,
        )

    def _base_box(self, x0: float, x1: float, top: float = 0.0):
        c = np.array([(x0 + x1) / 2, self.center[1], top - PLATE_THICKNESS / 2])
        h = np.array([(x1 - x0) / 2, self.extent[1] / 2, PLATE_THICKNESS / 2])
        return (c, h, 0.0)


@dataclass(kw_only=True)
class Flat(Terrain):
    """A flat ground with its surface at z = 0."""

    kind: ClassVar[str] = "flat"


@dataclass(kw_only=True)
class Rough(Terrain):
    """Gaussian-correlated random height field.

    amplitude: RMS height [m] about the mean (the mean surface is z = 0).
    correlation_length: l [m] of the autocorrelation C(r) = a^2 exp(-r^2/l^2),
      so C falls to 1/e of its peak at a horizontal lag r = l.
    cell_size: height-field grid spacing [m] (<= l / 4).
    height_range: vertical range [m] of the height field, centred on z = 0;
      amplitude must be <= height_range / 6 (peaks beyond +-3 RMS are clipped).
    flat_start: the ground is flat at z = 0 for x <= flat_start [m] (blended
      to the rough field over one correlation length beyond it), so a robot
      started at the origin with its feet at z = 0 is not launched out of
      the bumps; the KHR-3HV's toes are at x = 0.054 m.
    """

    kind: ClassVar[str] = "rough"
    seeded: ClassVar[bool] = True
    amplitude: float = 0.002
    correlation_length: float = 0.03
    cell_size: float = 0.005
    height_range: float = 0.02
    flat_start: float = 0.05

    def validate(self) -> None:
        c = type(self).__name__
        x1 = self.center[0] + self.extent[0] / 2
        if not (0 <= self.flat_start <= x1):
            raise _bad(c, "flat_start", self.flat_start, f"in [0, {x1:g}] m")
        if not (0 < self.height_range <= 1):
            raise _bad(c, "height_range", self.height_range, "in (0, 1] m")
        if not (0 <= self.amplitude <= self.height_range / 6):
            raise _bad(
                c,
                "amplitude",
                self.amplitude,
                f"in [0, height_range / 6 = {self.height_range / 6:g}] m",
            )
        if not (0 < self.correlation_length <= min(self.extent) / 4):
            raise _bad(
                c,
                "correlation_length",
                self.correlation_length,
                f"in (0, min(extent) / 4 = {min(self.extent) / 4:g}] m",
            )
        if not (0.0005 <= self.cell_size <= self.correlation_length / 4):
            raise _bad(
                c,
                "cell_size",
                self.cell_size,
                f"in [0.0005, correlation_length / 4 = "
                f"{self.correlation_length / 4:g}] m",
            )
        n = [round(e / self.cell_size) + 1 for e in self.extent]
        if n[0] * n[1] > 2_000_000:
            raise _bad(c, "cell_size", self.cell_size, "coarse enough for <= 2e6 cells")

    def grid(self) -> tuple[np.ndarray, np.ndarray]:
        """x (nx,) and y (ny,) of the height-field vertices [m]."""
        nx, ny = (round(e / self.cell_size) + 1 for e in self.extent)
        x = self.center[0] + np.linspace(-0.5, 0.5, nx) * self.extent[0]
        y = self.center[1] + np.linspace(-0.5, 0.5, ny) * self.extent[1]
        return x, y

    def height_grid(self) -> np.ndarray:
        """Heights (ny, nx) [m]: white noise filtered by FFT to the spectrum
        of C(r), then scaled to RMS = amplitude exactly (before clipping)."""
        x, y = self.grid()
        rng = np.random.default_rng(self.seed)
        noise = rng.standard_normal((len(y), len(x)))
        kx = 2 * np.pi * np.fft.fftfreq(len(x), d=self.cell_size)
        ky = 2 * np.pi * np.fft.fftfreq(len(y), d=self.cell_size)
        k2 = ky[:, None] ** 2 + kx[None, :] ** 2
        # PSD of exp(-r^2/l^2) is ~ exp(-k^2 l^2 / 4): filter by its root
        filt = np.exp(-k2 * self.correlation_length**2 / 8)
        h = np.fft.ifft2(np.fft.fft2(noise) * filt).real
        h -= h.mean()
        rms = h.std()
        if rms > 0:
            h *= self.amplitude / rms
        half = self.height_range / 2
        return np.clip(h, -half, half)

    def boxes(self):
        return []

    def surface_grid(self) -> np.ndarray:
        """height_grid() with the flat start area: what the model holds."""
        h = self.height_grid()
        if self.flat_start > 0:
            x, _ = self.grid()
            u = np.clip((x - self.flat_start) / self.correlation_length, 0, 1)
            h = h * (u * u * (3 - 2 * u))[None, :]
        return h

    def heights(self):
        return self.surface_grid(), self.height_range


@dataclass(kw_only=True)
class Steps(Terrain):
    """Flat ground, then `count` steps of rise `height` [m] (negative: down)
    and tread `run` [m] from x = start_x; the last step extends to the end."""

    kind: ClassVar[str] = "steps"
    height: float = 0.01
    run: float = 0.1
    count: int = 3
    start_x: float = 0.15

    def validate(self) -> None:
        c = type(self).__name__
        if not (-0.1 <= self.height <= 0.1) or self.height == 0:
            raise _bad(c, "height", self.height, "in [-0.1, 0.1] m, not 0")
        if not (0.01 <= self.run <= 10):
            raise _bad(c, "run", self.run, "in [0.01, 10] m")
        if not (isinstance(self.count, int) and 1 <= self.count <= 100):
            raise _bad(c, "count", self.count, "an integer in [1, 100]")
        x0, x1 = self._xrange()
        if not (x0 < self.start_x and self.start_x + self.count * self.run < x1):
            raise _bad(
                c,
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


@dataclass(kw_only=True)
class Obstacles(Terrain):
    """Flat ground with `count` random boxes: edge lengths in `size` [m],
    heights in `height` [m], none within `clear_radius` [m] of the origin."""

    kind: ClassVar[str] = "obstacles"
    seeded: ClassVar[bool] = True
    count: int = 20
    size: tuple[float, float] = (0.02, 0.06)
    height: tuple[float, float] = (0.002, 0.008)
    clear_radius: float = 0.1

    def validate(self) -> None:
        c = type(self).__name__
        if not (isinstance(self.count, int) and 0 <= self.count <= 1000):
            raise _bad(c, "count", self.count, "an integer in [0, 1000]")
        self.size = _check_pair(c, "size", self.size)
        self.height = _check_pair(c, "height", self.height)
        for name in ("size", "height"):
            a, b = getattr(self, name)
            if a > b or b > 0.5:
                raise _bad(c, name, (a, b), "(min, max) with 0 < min <= max <= 0.5 m")
        if not (0 <= self.clear_radius < min(self.extent) / 2):
            raise _bad(
                c,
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
    angle: float = math.radians(5.0)
    start_x: float = 0.15

    def validate(self) -> None:
        c = type(self).__name__
        if not (-0.5 <= self.angle <= 0.5):
            raise _bad(c, "angle", self.angle, "in [-0.5, 0.5] rad")
        x0, x1 = self._xrange()
        if not (x0 < self.start_x < x1):
            raise _bad(c, "start_x", self.start_x, f"in ({x0:g}, {x1:g}) m")

    def boxes(self):
        x0, x1 = self._xrange()
        length = (x1 - self.start_x) / math.cos(self.angle)
        t = PLATE_THICKNESS / 2
        u = np.array([math.cos(self.angle), 0.0, math.sin(self.angle)])
        n = np.array([-math.sin(self.angle), 0.0, math.cos(self.angle)])
        c = np.array([self.start_x, self.center[1], 0.0]) + u * length / 2 - n * t
        h = np.array([length / 2, self.extent[1] / 2, t])
        return [self._base_box(x0, self.start_x), (c, h, self.angle)]


@dataclass(kw_only=True)
class HeightMap(Terrain):
    """Heights read from a PNG (grey level in [0, 1]) or a .npy array, times
    height_scale [m per unit], over `extent`; row 0 is at the lowest y. The
    mean height is placed at z = 0. A relative path is relative to base_dir."""

    kind: ClassVar[str] = "heightmap"
    path: str = ""
    height_scale: float = 0.01
    base_dir: str = ""

    def validate(self) -> None:
        c = type(self).__name__
        if not (0 < self.height_scale <= 10):
            raise _bad(c, "height_scale", self.height_scale, "in (0, 10] m")
        p = self.resolved_path()
        if p.suffix.lower() not in (".png", ".npy") or not p.is_file():
            raise _bad(c, "path", self.path, "an existing .png or .npy file")
        h = self.height_grid()
        if h.ndim != 2 or min(h.shape) < 2 or not np.isfinite(h).all():
            raise _bad(c, "path", self.path, "a finite 2-D array, at least 2 x 2")

    def resolved_path(self) -> Path:
        p = Path(self.path)
        return p if p.is_absolute() or not self.base_dir else Path(self.base_dir) / p

    def height_grid(self) -> np.ndarray:
        p = self.resolved_path()
        if p.suffix.lower() == ".npy":
            a = np.load(p).astype(float)
        else:
            import matplotlib.image

            a = matplotlib.image.imread(p).astype(float)
            if a.ndim == 3:
                a = a[..., :3].mean(axis=2)
            a = a[::-1]  # image rows run top-down
        a = a * self.height_scale
        return a - a.mean()

    def metadata(self) -> dict:
        out = super().metadata()
        out.pop("base_dir")
        out["path"] = str(self.resolved_path())
        return out

    def boxes(self):
        return []

    def heights(self):
        h = self.height_grid()
        return h, max(2 * float(np.abs(h).max()), 1e-6)


class _Builder:
    """Adds a terrain to a spec: rigid world geoms and, for a compliant
    ground, the spring under each foot."""

    def __init__(self, terrain: Terrain, spec: mujoco.MjSpec):
        self.t = terrain
        self.spec = spec
        fr = terrain.friction
        self.condim = 6 if fr[2] > 0 else 4 if fr[1] > 0 else 3

    def build(self, feet: list[str]) -> None:
        t = self.t
        body = self.spec.worldbody
        for i, (c, h, pitch) in enumerate(t.boxes()):
            quat = [math.cos(pitch / 2), 0, -math.sin(pitch / 2), 0]
            self._geom(
                body,
                f"{PREFIX}box{i}",
                mujoco.mjtGeom.mjGEOM_BOX,
                pos=c,
                size=h,
                quat=quat,
            )
        hf = t.heights()
        if hf is not None:
            self._hfield(body, *hf)
        if feet:
            self._spring(feet)

    def _spring(self, feet: list[str]) -> None:
        t = self.t
        joints = []
        for name in feet:
            foot = self.spec.body(name)
            if foot is None:
                raise ValueError(f"feet: no body {name!r} in the model")
            if len(foot.joints):
                raise ValueError(f"feet: body {name!r} already has a joint")
            foot.explicitinertial = True
            foot.mass = SOLE_BODY_MASS
            foot.ipos = [0, 0, 0]
            foot.inertia = [SOLE_BODY_MASS * 1e-4] * 3
            j = foot.add_joint(
                name=f"{PREFIX}{name}_z",
                type=mujoco.mjtJoint.mjJNT_SLIDE,
                axis=[0, 0, 1],
            )
            j.stiffness = [t.stiffness, 0, 0]
            j.damping = [t.damping, 0, 0]
            j.armature = t.effective_plate_mass
            joints.append(j.name)
        _pad_keyframes(self.spec, set(joints))

    def _hfield(self, body, heights, zrange):
        del zrange  # validated in the config; the data's own span is used
        t = self.t
        ny, nx = heights.shape
        name = f"{PREFIX}hfield"
        # MuJoCo normalises elevation data to [0, 1]: span it exactly
        lo, hi = float(heights.min()), float(heights.max())
        span = max(hi - lo, 1e-9)
        data = (heights - lo) / span
        self.spec.add_hfield(
            name=name,
            nrow=ny,
            ncol=nx,
            size=[t.extent[0] / 2, t.extent[1] / 2, span, PLATE_THICKNESS],
            userdata=data.ravel().astype(np.float32).tolist(),
        )
        pos = [t.center[0], t.center[1], lo]
        g = self._geom(
            body, name, mujoco.mjtGeom.mjGEOM_HFIELD, pos=pos, hfieldname=name
        )
        g.solref = list(HFIELD_SOLREF)
        g.conaffinity = HFIELD_AFFINITY
        g.condim = min(HFIELD_CONDIM, self.condim)

    def _geom(self, body, name, gtype, **kw):
        g = body.add_geom(name=name, type=gtype, **kw)
        g.contype = 0  # ground pieces never collide with each other
        g.conaffinity = BOX_AFFINITY
        g.priority = GROUND_PRIORITY
        g.condim = self.condim
        g.friction = list(self.t.friction)
        g.solref = list(CONTACT_SOLREF)
        g.solimp = list(CONTACT_SOLIMP)
        g.mass = 0.0
        g.density = 0.0
        g.rgba = [0.55, 0.5, 0.42, 1]
        return g


_NQ = {
    mujoco.mjtJoint.mjJNT_FREE: 7,
    mujoco.mjtJoint.mjJNT_BALL: 4,
    mujoco.mjtJoint.mjJNT_SLIDE: 1,
    mujoco.mjtJoint.mjJNT_HINGE: 1,
}


def _pad_keyframes(spec: mujoco.MjSpec, new: set[str]) -> None:
    """Insert a 0 (spring at rest) into every keyframe's qpos where the new
    joints sit in the model's depth-first joint order."""
    where: list[int] = []
    adr = 0

    def walk(body):
        nonlocal adr
        for j in body.joints:
            if j.name in new:
                where.append(adr)
            else:
                adr += _NQ[j.type]
        for child in body.bodies:
            walk(child)

    walk(spec.worldbody)
    for key in spec.keys:
        q = list(key.qpos)
        if len(q) == adr:  # a keyframe sized for the model without springs
            for i in reversed(where):
                q.insert(i, 0.0)
            key.qpos = q


KINDS: dict[str, type[Terrain]] = {
    k.kind: k for k in (Flat, Rough, Steps, Obstacles, Slope, HeightMap)
}


def replace(t: Terrain, **changes: Any) -> Terrain:
    """A copy of t with fields changed (validated again)."""
    return dataclasses.replace(t, **changes)


__all__ = [
    "Flat",
    "HeightMap",
    "KINDS",
    "Obstacles",
    "Rough",
    "Slope",
    "Steps",
    "Terrain",
    "replace",
]
