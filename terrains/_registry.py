"""Named presets and TOML files."""

from __future__ import annotations

import math
import tomllib
from collections.abc import Callable
from pathlib import Path

from ._base import Terrain
from ._boxes import Flat, Obstacles, Slope, Steps
from ._heightfields import Rough
from ._kinds import from_dict

# Paper's grounds (docs/terrains.md gives the reasoning).
HARD = dict(stiffness=1e5, damping=750.0, plate_mass=0.5)
SOFT = dict(stiffness=5e3, damping=500.0, plate_mass=0.5)
ROUGH = dict(amplitude=0.002, correlation_length=0.03, cell_size=0.005)
# ground ahead of the robot: 1.75 m of it for a 20 s walk, and 1 m to
# either side: on bumps the walk turns (its heading changed by 16 deg on
# average in 20 s, up to 85 deg; |y| reached 0.32 m), and on a 0.6 m wide
# ground most of its falls were walks off the edge (docs/terrains.md)
AHEAD = dict(extent=(2.0, 2.0), center=(0.8, 0.0))

PRESETS: dict[str, Callable[[], Terrain]] = {
    "smooth-hard": lambda: Flat(**HARD, **AHEAD),
    "smooth-soft": lambda: Flat(**SOFT, **AHEAD),
    "non-smooth-hard": lambda: Rough(**HARD, **ROUGH, **AHEAD, seed=1),
    "non-smooth-soft": lambda: Rough(**SOFT, **ROUGH, **AHEAD, seed=1),
    "rigid-flat": lambda: Flat(),
    "rough-large": lambda: Rough(
        amplitude=0.004,
        correlation_length=0.06,
        cell_size=0.01,
        height_range=0.03,
        **AHEAD,
    ),
    "stairs-up": lambda: Steps(height=0.01, run=0.1, count=3, **HARD),
    "stairs-down": lambda: Steps(height=-0.01, run=0.1, count=3, **HARD),
    "obstacles": lambda: Obstacles(count=20, seed=1, **HARD),
    "slope-5deg": lambda: Slope(angle=math.radians(5.0), **HARD),
}


def names() -> list[str]:
    return sorted(PRESETS)


def preset(name: str) -> Terrain:
    """A fresh copy of a named preset."""
    if name not in PRESETS:
        raise ValueError(f"preset = {name!r} is unknown: must be one of {names()}")
    return PRESETS[name]()


def load_toml(path: str | Path, *, _chain: tuple[Path, ...] = ()) -> Terrain:
    """A terrain from a TOML file: `kind` and the dataclass fields, or
    `preset = "<name>"` and fields that override the preset's. A file that
    includes itself, directly or through others, is an error naming the
    cycle."""
    path = Path(path)
    real = path.resolve()
    if real in _chain:
        names = [p.name for p in (*_chain[_chain.index(real) :], real)]
        raise ValueError(
            f"terrain file {path.name!r} includes itself: {' -> '.join(names)}"
        )
    try:
        from khr3hv.fields import load_toml as _load

        with open(path, "rb") as f:
            d = _load(f)
    except tomllib.TOMLDecodeError as e:
        raise ValueError(f"{path.name}: malformed TOML: {e}") from None
    except RecursionError:
        raise ValueError(f"{path.name}: malformed TOML: nested too deeply") from None
    except UnicodeDecodeError as e:
        raise ValueError(
            f"{path.name}: not UTF-8 text (byte {e.start}); a TOML file must be UTF-8"
        ) from None
    if "terrain" in d and isinstance(d["terrain"], dict) and len(d) == 1:
        d = d["terrain"]
    return from_table(
        d, where=path.name, base_dir=str(path.parent), _chain=(*_chain, real)
    )


def from_table(
    d: dict,
    *,
    where: str = "terrain",
    base_dir: str = "",
    _chain: tuple[Path, ...] = (),
) -> Terrain:
    """A terrain from a table: `kind` and the dataclass fields, or `preset`
    (a name, or a .toml file relative to base_dir) and fields that override
    the preset's. A single number for friction sets its sliding coefficient
    and keeps the preset's torsional and rolling ones."""
    d = dict(d)
    if "preset" not in d:
        return from_dict(d, where=where, base_dir=base_dir)
    name = d.pop("preset")
    if not isinstance(name, str):
        raise ValueError(
            f"{where}: preset = {name!r}: must be a preset name or a .toml file, "
            f"one of {names()}"
        )
    from khr3hv.fields import preset_file

    p = preset_file(name, base_dir)
    if p is not None and not p.is_file():
        raise ValueError(f"{where}: terrain file {name!r} does not exist")
    base = preset(name) if p is None else load_toml(p, _chain=_chain)
    if "kind" in d and d.pop("kind") != base.kind:
        raise ValueError(f"{where}: kind must match preset kind {base.kind!r}")
    if not d:
        return base
    if isinstance(d.get("friction"), int | float) and not isinstance(
        d["friction"], bool
    ):
        d["friction"] = (float(d["friction"]), *base.friction[1:])
    fields = {**base.metadata(), **d}
    fields.pop("effective_plate_mass", None)
    if base.kind == "heightmap" and "path" in d:
        fields["base_dir"] = base_dir  # the override's path: ours to resolve
    # else the base's metadata gives its path resolved already
    return from_dict(fields, where=where)


def get(name_or_path: str | Path | Terrain) -> Terrain:
    """A preset by name, a terrain from a .toml path, or a Terrain as is."""
    if isinstance(name_or_path, Terrain):
        return name_or_path
    s = str(name_or_path)
    if s.endswith(".toml"):
        return load_toml(s)
    return preset(s)


__all__ = ["PRESETS", "from_table", "get", "load_toml", "names", "preset"]
