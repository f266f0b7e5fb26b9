"""The terrain base class: compliance, friction and extent of the ground, and
how a terrain goes into a model.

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

import copy
import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import mujoco
import numpy as np

from khr3hv.fields import Limit, OrNone, TupleOf, check, field, out_of_range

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
# point they doubled the constraint rows (docs/performance.md). A sole on
# one or two bumps then pivots freely: 4 (torsional) takes a third to a
# half off the walk's heading drift (docs/experiments/balance.md)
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
HFIELD = f"{PREFIX}hfield"  # the height field and its geom


# the items of the (x, y) pairs
POSITIVE_X = Limit(float, 0.0, None, lo_open=True, unit="m", help="x")
POSITIVE_Y = Limit(float, 0.0, None, lo_open=True, unit="m", help="y")
ANY_X = Limit(float, unit="m", help="x")
ANY_Y = Limit(float, unit="m", help="y")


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
    # does `seed` change only the heights (a model built on another seed is
    # reseed_model's copy)?
    seed_sets_heights: ClassVar[bool] = False
    stiffness: float | None = field(
        None,
        OrNone(float, 10.0, 1e6, unit="N/m", help="k_g under one foot; None: rigid"),
    )
    damping: float = field(
        0.0, Limit(float, 0.0, 1e4, unit="N s/m", help="b under one foot")
    )
    plate_mass: float | None = field(
        None,
        OrNone(
            float,
            0.001,
            100.0,
            unit="kg",
            help="m_g moving with one footprint; None: sized for a 1 ms step",
        ),
    )
    friction: tuple[float, float, float] = field(
        (1.0, 0.005, 0.0001),
        TupleOf(
            items=(
                Limit(float, 0.0, 10.0, lo_open=True, help="sliding"),
                Limit(float, 0.0, 1.0, unit="m", help="torsional"),
                Limit(float, 0.0, 1.0, unit="m", help="rolling"),
            ),
            help="friction coefficients",
        ),
    )
    extent: tuple[float, float] = field(
        (1.2, 0.6), TupleOf(items=(POSITIVE_X, POSITIVE_Y), unit="m", help="size")
    )
    center: tuple[float, float] = field(
        (0.3, 0.0), TupleOf(items=(ANY_X, ANY_Y), unit="m", help="centre")
    )
    seed: int = field(0, Limit(int, 0, None, help="seed of generated geometry"))

    def __post_init__(self) -> None:
        name = f"{type(self).__name__}."
        check(self, name)
        if self.stiffness is not None and self.plate_mass is not None:
            lo = self._min_plate_mass()
            if self.plate_mass < lo:
                raise out_of_range(
                    name + "plate_mass",
                    self.plate_mass,
                    f">= max(5 * stiffness * dt^2, damping * dt / 2) = {lo:g} kg "
                    "(dt = 1 ms) for a stable contact",
                )
        self.validate()

    def validate(self) -> None:
        """Checks of one field against another; subclasses override."""

    def _out_of_range(self, name: str, value: Any, words: str) -> ValueError:
        return out_of_range(f"{type(self).__name__}.{name}", value, words)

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
        data, lo, span = _hfield_data(heights)
        self.spec.add_hfield(
            name=HFIELD,
            nrow=ny,
            ncol=nx,
            size=_hfield_size(t, span),
            userdata=data.tolist(),
        )
        pos = [t.center[0], t.center[1], lo]
        g = self._geom(
            body, HFIELD, mujoco.mjtGeom.mjGEOM_HFIELD, pos=pos, hfieldname=HFIELD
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


def _hfield_data(heights: np.ndarray) -> tuple[np.ndarray, float, float]:
    """(elevation data as the model holds it: in [0, 1], float32, row-major;
    the lowest height [m]; the span [m]) of heights (ny, nx) [m]. MuJoCo
    normalises elevation data to [0, 1]: this spans it exactly."""
    lo, hi = float(heights.min()), float(heights.max())
    span = max(hi - lo, 1e-9)
    return ((heights - lo) / span).ravel().astype(np.float32), lo, span


def _hfield_size(t: Terrain, span: float) -> list[float]:
    return [t.extent[0] / 2, t.extent[1] / 2, span, PLATE_THICKNESS]


def reseed_model(
    model: mujoco.MjModel, t: Terrain, heights: np.ndarray | None = None
) -> mujoco.MjModel | None:
    """A copy of `model` with the height field of `t`, where `model` was built
    on a ground that differs from `t` only in its seed and `t`'s seed sets
    only its heights (`seed_sets_heights`): the model that building on `t`
    gives, byte for byte, without compiling it again. None where `model` has
    no height field of this package's or other geoms share its body (their
    bounding volume would need the compiler). The model's statistic is
    kept: in a scene that does not set its centre and extent (the
    package's scene.xml does) the compiler takes them from the geometry,
    the ground's included, and the copy differs there (make_batch checks).
    `heights`: t.heights()'s array where it is at hand.

    The compiler derives nothing else from the heights than the field's
    span: the data, the field's size, its geom's position, and the geom's
    size, box, bounding radius and its body's bounding volume, which are
    taken from a compile of the field alone (four vertices)."""
    if heights is None:
        hf = t.heights()
        heights = None if hf is None else hf[0]
    h = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_HFIELD, HFIELD)
    g = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, HFIELD)
    if heights is None or h < 0 or g < 0:
        return None
    b = model.geom_bodyid[g]
    if model.body_geomnum[b] != 1 or model.body_bvhnum[b] != 1:
        return None
    data, lo, span = _hfield_data(heights)
    adr, n = model.hfield_adr[h], model.hfield_nrow[h] * model.hfield_ncol[h]
    if data.size != n:
        return None
    alone = mujoco.MjSpec()
    alone.add_hfield(
        name=HFIELD, nrow=2, ncol=2, size=_hfield_size(t, span), userdata=[0, 1, 0, 1]
    )
    pos = [*model.geom_pos[g, :2], lo]
    alone.worldbody.add_geom(
        name=HFIELD, type=mujoco.mjtGeom.mjGEOM_HFIELD, pos=pos, hfieldname=HFIELD
    )
    one = alone.compile()
    m = copy.copy(model)
    m.hfield_data[adr : adr + n] = data
    m.hfield_size[h] = one.hfield_size[0]
    m.geom_pos[g] = one.geom_pos[0]
    for name in ("geom_size", "geom_aabb", "geom_rbound"):
        getattr(m, name)[g] = getattr(one, name)[0]
    m.bvh_aabb[model.body_bvhadr[b]] = one.bvh_aabb[0]
    return m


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


def replace(t: Terrain, **changes: Any) -> Terrain:
    """A copy of t with fields changed (validated again)."""
    return dataclasses.replace(t, **changes)
