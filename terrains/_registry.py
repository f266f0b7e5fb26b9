"""Named presets, TOML files, and batches of terrains."""

from __future__ import annotations

import math
import os
import tomllib
from collections.abc import Callable, Collection, Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import mujoco
import mujoco.batch
import numpy as np

from ._core import Flat, Obstacles, Rough, Slope, Steps, Terrain, replace
from ._kinds import from_dict

# Paper's grounds (docs/terrains.md gives the reasoning).
HARD = dict(stiffness=1e5, damping=750.0, plate_mass=0.5)
SOFT = dict(stiffness=5e3, damping=500.0, plate_mass=0.5)
ROUGH = dict(amplitude=0.002, correlation_length=0.03, cell_size=0.005)
# rough ground ahead of the robot: 1.75 m of it for a 20 s walk
AHEAD = dict(extent=(2.0, 0.6), center=(0.8, 0.0))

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


def make_batch(
    build_model: Callable[[Terrain], mujoco.MjModel],
    configs: Sequence[Terrain | str],
    nthread: int = 0,
    **batch_kw,
) -> mujoco.batch.Batch:
    """One mujoco.batch.Batch, simulation i on terrain configs[i].

    build_model(terrain) -> MjModel builds each scene. Where the models differ
    only in per-simulation model fields (stiffness, damping, friction, masses),
    those fields are expanded on the first model; otherwise (other height
    fields, geometry) each simulation gets its own model via set_models, which
    needs the same sizes (same kind and grid; all rigid or all compliant).
    """
    terrains = [get(c) for c in configs]
    if not terrains:
        raise ValueError("configs = [] is out of range: must hold >= 1 terrain")
    # one build per distinct geometry and contact setting: the seed of an
    # unseeded kind (flat, steps, slope, ...) changes nothing
    keys = [repr(t if t.seeded else replace(t, seed=0)) for t in terrains]
    first: dict[str, Terrain] = {}
    for k, t in zip(keys, terrains, strict=True):
        first.setdefault(k, t)
    workers = min(len(first), nthread or os.cpu_count() or 1)
    if workers > 1:
        # MuJoCo's compiler releases the GIL: the builds run side by side
        with ThreadPoolExecutor(workers) as pool:
            built = dict(zip(first, pool.map(build_model, first.values()), strict=True))
    else:
        built = {k: build_model(t) for k, t in first.items()}
    models = [built[k] for k in keys]
    base = models[0]
    batch = mujoco.batch.Batch(base, len(models), nthread, **batch_kw)
    diffs = differing_fields(models, within=mujoco.batch.MODEL_FIELDS)
    if diffs is not None:
        for name in sorted(diffs):
            arr = batch.expand(name)
            for i, m in enumerate(models):
                arr[i] = getattr(m, name)
    else:
        batch.set_models(models)
    return batch


def differing_fields(
    models: Sequence[mujoco.MjModel], within: Collection[str] | None = None
) -> set[str] | None:
    """Model array fields that differ between models; None if sizes differ
    or the option, statistic or visual structs do (those are not arrays),
    and with `within` as soon as a field outside it differs."""
    base = models[0]
    names = _array_fields(base)
    out: set[str] = set()
    for m in models[1:]:
        if m is base:
            continue
        # the structs compare field by field in C++ (no formatting)
        if m.opt != base.opt or m.stat != base.stat or m.vis != base.vis:
            return None
        for n in names:
            a, b = getattr(base, n), getattr(m, n)
            if a.shape != b.shape:
                return None
            if n in out or a.tobytes() == b.tobytes():  # same bits: equal
                continue
            if not np.array_equal(a, b, equal_nan=True):
                if within is not None and n not in within:
                    return None
                out.add(n)
    return out


def _array_fields(model: mujoco.MjModel) -> tuple[str, ...]:
    """The names of an MjModel's array fields (the same for every model)."""
    global _ARRAY_FIELDS
    if _ARRAY_FIELDS is None:
        _ARRAY_FIELDS = tuple(
            n
            for n in dir(model)
            if not n.startswith("_") and isinstance(getattr(model, n, None), np.ndarray)
        )
    return _ARRAY_FIELDS


_ARRAY_FIELDS: tuple[str, ...] | None = None


__all__ = [
    "PRESETS",
    "differing_fields",
    "get",
    "from_table",
    "load_toml",
    "make_batch",
    "names",
    "preset",
    "replace",
]
