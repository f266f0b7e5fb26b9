"""The installed package carries everything it needs."""

import os
import subprocess
import sys
from pathlib import Path

import mujoco
import pytest

import khr3hv
from khr3hv import paths, robot, sensor

REPO = Path(__file__).parents[1]


def test_assets_and_plugin_ship_with_the_package():
    assert (paths.ROBOT_DIR / "khr3hv.xml").is_file()
    assert (paths.ROBOT_DIR / "scene.xml").is_file()
    lib = khr3hv.plugin_library()
    assert lib.is_file() and lib.parent == Path(khr3hv.__file__).parent


@pytest.mark.parametrize(
    "name", ["khr3hv.controllers", "khr3hv.terrains", "khr3hv.sensor", "khr3hv.cli"]
)
def test_each_subpackage_imports_first_in_a_fresh_interpreter(name):
    """Imported first, alone (this suite's process has them all already):
    no module depends on another having been imported before it."""
    r = subprocess.run(
        [sys.executable, "-c", f"import {name}"], capture_output=True, text=True
    )
    assert r.returncode == 0, r.stderr


def test_plugin_loads_idempotently_and_compiles():
    assert khr3hv.plugin_library() == khr3hv.plugin_library()
    spec = mujoco.MjSpec()
    body = spec.worldbody.add_body(name="b")
    body.add_site(name="s")
    sensor.add_flexiforce(spec, name="ff", site="s")
    model = spec.compile()
    assert model.nplugin == 1 and model.sensor("ff").dim[0] == sensor.NOUT


@pytest.mark.slow
def test_non_editable_install_works_from_another_directory(tmp_path):
    """`pip install .` (a wheel, not the source tree) finds its plugin and
    assets; run from a directory that holds no source."""
    target = tmp_path / "site"
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "install",
            "-q",
            "--no-deps",
            "--target",
            str(target),
            str(REPO),
        ],
        check=True,
        capture_output=True,
    )
    code = (
        "import khr3hv, mujoco\n"
        "from khr3hv import scene, robot\n"
        "m = scene.build_model(); d = mujoco.MjData(m)\n"
        "robot.reset(m, d, 'stable')\n"
        "[mujoco.mj_step(m, d) for _ in range(200)]\n"
        "print(khr3hv.__file__)\n"
        "print(sum(d.sensor(n).data[0] for n in robot.sensor_names()))\n"
    )
    env = {**os.environ, "PYTHONPATH": str(target)}
    out = subprocess.run(
        [sys.executable, "-c", code],
        cwd=tmp_path,
        env=env,
        check=True,
        capture_output=True,
        text=True,
    ).stdout.split()
    assert Path(out[0]).is_relative_to(target)
    assert float(out[1]) > 0.9 * robot.MASS * 9.81
