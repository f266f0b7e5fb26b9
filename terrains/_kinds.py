"""Terrain kinds: the built-ins and those other packages declare (entry
points `khr3hv.terrains`, khr3hv.plugins), and a terrain from a dict."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

from khr3hv import plugins as _plugins

from ._base import Terrain
from ._boxes import Flat, Obstacles, Slope, Steps
from ._heightfields import HeightMap, Rough

KINDS: dict[str, type[Terrain]] = {
    k.kind: k for k in (Flat, Rough, Steps, Obstacles, Slope, HeightMap)
}
_PLUGINS: list[_plugins.Plugin] | None = None  # entry points, checked


def register(kind: str) -> Callable[[type], type]:
    """Class decorator: a Terrain subclass (a kw_only dataclass) as the
    terrain kind `kind` (`kind = "..."` in a scenario's [terrain] table)."""

    def deco(cls: type) -> type:
        if not (isinstance(cls, type) and issubclass(cls, Terrain)):
            raise TypeError(f"terrain kind {kind!r}: {cls!r} is not a Terrain")
        if kind in KINDS:
            owner = KINDS[kind].__module__
            raise ValueError(f"terrain kind {kind!r} is already registered by {owner}")
        cls.kind = kind
        KINDS[kind] = cls
        return cls

    return deco


def plugins() -> list[_plugins.Plugin]:
    """The terrain kinds other packages declare, loaded once; each checked
    to have registered its entry point's name with the class it names."""
    global _PLUGINS
    if _PLUGINS is None:
        _PLUGINS = []  # a plugin's module that looks a kind up meanwhile
        _PLUGINS = _plugins.checked(
            "terrains",
            lambda name, obj: KINDS.get(name) is obj,
            "khr3hv.terrains.register(NAME)",
        )
    return _PLUGINS


def forget_plugins() -> None:
    """Drop the plugins' kinds; the next lookup loads them again (tests)."""
    global _PLUGINS
    for p in _PLUGINS or []:
        if p.error is None:
            KINDS.pop(p.name, None)
    _PLUGINS = None
    _plugins.reload()


def kinds() -> dict[str, type[Terrain]]:
    """Every terrain kind by name, the plugins' included."""
    plugins()
    return dict(KINDS)


def kind_class(kind, where: str = "terrain") -> type[Terrain]:
    """The class of a terrain kind; a broken plugin's one line, or the
    kinds allowed, if there is none."""
    known = kinds()
    if kind in known:
        return known[kind]
    for p in plugins():
        if p.name == kind and p.error is not None:
            raise _plugins.PluginError(f"{where}: {p.message()}")
    raise ValueError(f"{where}: kind = {kind!r} is not one of {sorted(known)}")


def from_dict(d: dict, *, where: str = "terrain", base_dir: str = "") -> Terrain:
    """A terrain from a dict: 'kind' and the dataclass fields."""
    d = dict(d)
    cls = kind_class(d.pop("kind", None), where)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(d) - names)
    if unknown:
        raise ValueError(
            f"{where}: unknown field(s) {unknown} for kind {cls.kind!r}; "
            f"allowed: {sorted(names)}"
        )
    from khr3hv.fields import check_numbers

    check_numbers(cls, d, f"{where}: ")
    for k, v in d.items():
        if isinstance(v, list):
            d[k] = tuple(v)
    if cls is HeightMap and base_dir and "base_dir" not in d:
        d["base_dir"] = base_dir
    try:
        return cls(**d)
    except TypeError as e:
        raise ValueError(f"{where}: {e}") from None
