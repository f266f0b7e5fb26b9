"""The installed package carries everything it needs."""

import importlib
import os
from pathlib import Path

import mujoco

import khr3hv
from khr3hv import paths, sensor


def test_assets_and_plugin_ship_with_the_package():
    assert (paths.ROBOT_DIR / "khr3hv.xml").is_file()
    assert (paths.ROBOT_DIR / "scene.xml").is_file()
    lib = khr3hv.plugin_library()
    assert lib.is_file() and lib.parent == Path(khr3hv.__file__).parent


def test_subpackages_import_from_the_package():
    for name in ("khr3hv.controllers", "khr3hv.terrains", "khr3hv.sensor"):
        importlib.import_module(name)


def test_plugin_loads_idempotently_and_compiles():
    assert khr3hv.plugin_library() == khr3hv.plugin_library()
    spec = mujoco.MjSpec()
    body = spec.worldbody.add_body(name="b")
    body.add_site(name="s")
    sensor.add_flexiforce(spec, name="ff", site="s")
    model = spec.compile()
    assert model.nplugin == 1 and model.sensor("ff").dim[0] == sensor.NOUT


def test_ci_tests_the_installed_copy():
    if os.environ.get("CI"):
        assert "site-packages" in khr3hv.__file__, khr3hv.__file__
