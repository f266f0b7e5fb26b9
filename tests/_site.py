"""Installing a package for a test without pip or a network: its modules
and a `*.dist-info` with its entry_points.txt in a site directory, which
importlib.metadata finds on sys.path / PYTHONPATH as it finds pip's."""

import textwrap
import tomllib
from pathlib import Path


def install(site: Path, dist: str, modules: dict[str, str], groups: dict) -> Path:
    """Write modules ({name: source}) and a dist-info declaring `groups`
    ({group: {name: "module:Class"}}) into site."""
    site.mkdir(parents=True, exist_ok=True)
    for name, text in modules.items():
        (site / f"{name}.py").write_text(textwrap.dedent(text))
    info = site / f"{dist.replace('-', '_')}-0.1.0.dist-info"
    info.mkdir()
    meta = f"Metadata-Version: 2.1\nName: {dist}\nVersion: 0.1.0\n"
    (info / "METADATA").write_text(meta)
    eps = "".join(
        f"[{g}]\n" + "".join(f"{n} = {v}\n" for n, v in names.items()) + "\n"
        for g, names in groups.items()
    )
    (info / "entry_points.txt").write_text(eps)
    return site


def install_project(site: Path, project: Path) -> Path:
    """A one-module project (pyproject.toml with [tool.setuptools]
    py-modules) into site, as `pip install project` would."""
    py = tomllib.loads((project / "pyproject.toml").read_text())
    meta, mods = py["project"], py["tool"]["setuptools"]["py-modules"]
    src = {m: (project / f"{m}.py").read_text() for m in mods}
    return install(site, meta["name"], src, meta["entry-points"])
