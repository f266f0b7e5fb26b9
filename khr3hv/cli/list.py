"""`khr3hv list`: the controllers, terrain kinds and terrain presets this
installation can name, and the package each comes from (the built-ins, or
another package's entry point: khr3hv.plugins)."""

from __future__ import annotations

import argparse
import sys

from khr3hv.cli import error


def _rows(registered: list[str], found) -> list[tuple[str, str]]:
    """(name, where it comes from) for each registered name."""
    by_name = {p.name: p for p in found if p.error is None}
    return [
        (
            n,
            f"{by_name[n].package} ({by_name[n].value})"
            if n in by_name
            else "built-in",
        )
        for n in registered
    ]


def handle(args: argparse.Namespace) -> int:
    from khr3hv import controllers, terrains

    c_found, t_found = controllers.plugins(), terrains.plugins()
    sections = [
        ("controllers", _rows(controllers.names(), c_found)),
        ("terrain kinds", _rows(sorted(terrains.kinds()), t_found)),
        ("terrain presets", [(n, "built-in") for n in terrains.names()]),
    ]
    for title, rows in sections:
        print(f"{title}:")
        w = max(len(n) for n, _ in rows)
        for n, where in rows:
            print(f"  {n:<{w}}  {where}")
    broken = [p for p in (*c_found, *t_found) if p.error is not None]
    for p in broken:
        error("list", p.message())
    if broken:
        print(
            f"{len(broken)} plugin(s) could not be loaded; the others work",
            file=sys.stderr,
        )
        return 2
    return 0


HELP = "the controllers and terrains installed, and from which package"
DESCRIPTION = (
    "List the controllers, terrain kinds and presets that "
    "scenarios, sweeps and the walk environment can name: the built-ins "
    "and those other packages declare in the entry-point groups "
    "khr3hv.controllers and khr3hv.terrains. Exits 2 if a plugin could "
    "not be loaded."
)


def register(p) -> None:
    """The command takes no arguments."""
