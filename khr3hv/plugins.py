"""Controllers and terrain kinds from other packages, found through entry
points (docs/controllers.md).

A package declares them in its pyproject.toml:

    [project.entry-points."khr3hv.controllers"]
    reflex = "khr3hv_reflex:Reflex"

    [project.entry-points."khr3hv.terrains"]
    ramp = "khr3hv_reflex:Ramp"

Loading an entry point imports its module, whose decorator registers the
class (`khr3hv.controllers.register(NAME, ConfigClass)`,
`khr3hv.terrains.register(NAME)`), as the built-ins are. The registries
load their group the first time a name is looked up, once per process, so
every command, a sweep's Ray workers and the Python API see the same
names. A plugin that fails to import, or whose class does not register the
entry point's name (a name already taken included), is kept as broken: the
built-ins and the other plugins still work, and naming it gives one line
that names its package and its entry point (PluginError).
"""

from __future__ import annotations

import dataclasses
import sys
from dataclasses import dataclass
from importlib import metadata
from typing import Any

GROUPS = {"controllers": "khr3hv.controllers", "terrains": "khr3hv.terrains"}
WHAT = {"controllers": "controller", "terrains": "terrain kind"}


class PluginError(ValueError):
    """A plugin was named that could not be loaded (one line)."""


@dataclass(frozen=True)
class Plugin:
    """One entry point: its group ("controllers" or "terrains"), name,
    value ("module:Class"), the distribution that declares it, and the
    loaded object or why it could not be loaded."""

    group: str
    name: str
    value: str
    package: str
    obj: Any = None
    error: str | None = None

    @property
    def where(self) -> str:
        return (
            f"package {self.package!r}, entry point {self.name} = {self.value!r}"
            f" in {GROUPS[self.group]!r}"
        )

    def message(self) -> str:
        return f"{WHAT[self.group]} {self.name!r} ({self.where}) {self.error}"

    def failed(self, why: str) -> Plugin:
        return dataclasses.replace(self, obj=None, error=why)


_LOADED: dict[str, list[Plugin]] = {}


def load(group: str) -> list[Plugin]:
    """The group's entry points, each imported once per process (in name
    order); a failure is recorded on its Plugin, never raised."""
    if group not in GROUPS:
        raise KeyError(group)
    if group in _LOADED:
        return _LOADED[group]
    _LOADED[group] = []  # a plugin module that looks names up meanwhile
    found = []
    eps = metadata.entry_points(group=GROUPS[group])
    for ep in sorted(eps, key=lambda e: (e.name, e.value)):
        dist = getattr(ep, "dist", None)
        p = Plugin(group, ep.name, ep.value, dist.name if dist else "?")
        try:
            p = dataclasses.replace(p, obj=ep.load())
        except Exception as e:  # a plugin's own fault: reported, not raised
            p = p.failed(f"failed to import: {type(e).__name__}: {e}")
        found.append(p)
    _LOADED[group] = found
    return found


def checked(group: str, registered, decorator: str) -> list[Plugin]:
    """load(group), each plugin checked with registered(name, obj): did
    loading it register its entry point's name with the object it names."""
    found = []
    for p in load(group):
        if p.error is None and not registered(p.name, p.obj):
            p = p.failed(
                f"does not register {p.name!r}: decorate the class with {decorator}"
            )
        found.append(p)
    return found


def reload() -> None:
    """Forget what was loaded, the plugins' modules included, so that the
    next lookup imports them again (tests that install an entry point)."""
    for found in _LOADED.values():
        for p in found:
            sys.modules.pop(p.value.partition(":")[0].strip(), None)
    _LOADED.clear()
