"""Controllers and terrain kinds from other packages (entry points): the
example package under examples/reflex_controller, installed into a
temporary directory as a `*.dist-info` with its entry_points.txt (no
network, no global install), reaches `run`, `list`, a two-point sweep on
threads and on Ray, and the walk environment; a broken plugin and a taken
name get one line naming the package and the entry point, and a plugin
controller that raises fails its simulations, not the batch."""

import json
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest
from _common import QUICK_RUN
from _site import install, install_project

from khr3hv import cli, config, controllers, episode, sweep, terrains

REPO = Path(__file__).resolve().parents[1]
EXAMPLE = REPO / "examples" / "reflex_controller"


def install_example(site: Path) -> Path:
    return install_project(site, EXAMPLE)


@pytest.fixture
def site(tmp_path, monkeypatch):
    """A site directory on sys.path and PYTHONPATH (subprocesses, Ray
    workers), the registries looked up again before and after."""
    d = tmp_path / "site"
    d.mkdir()
    monkeypatch.syspath_prepend(str(d))
    pp = os.environ.get("PYTHONPATH")
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(filter(None, [str(d), pp])))
    controllers.forget_plugins()
    terrains.forget_plugins()
    yield d
    controllers.forget_plugins()
    terrains.forget_plugins()


def khr3hv(*args, cwd):
    return subprocess.run(
        [sys.executable, "-m", "khr3hv", *args],
        cwd=cwd,
        capture_output=True,
        text=True,
    )


def test_example_package_registers_its_controller_and_terrain(site):
    install_example(site)
    assert "reflex" in controllers.names() and "ridges" in terrains.kinds()
    p = {x.name: x for x in controllers.plugins()}["reflex"]
    assert p.package == "khr3hv-reflex" and p.value == "khr3hv_reflex:Reflex"
    # its fields are validated as the built-ins' are, named as the field
    with pytest.raises(
        config.ConfigError,
        match=r"\[controller\] v_margin = 9.0 is out of range: must be in \(0, 5\) V",
    ):
        config.load({"controller": {"name": "reflex", "v_margin": 9.0}})
    with pytest.raises(config.ConfigError, match="'reflex' has no v_ref"):
        config.load({"controller": {"name": "reflex", "v_ref": 0.7}})
    t = terrains.from_dict({"kind": "ridges", "height": 0.003, "count": 5})
    assert t.kind == "ridges" and t.metadata()["count"] == 5
    cfg = config.load(
        {"terrain": {"kind": "ridges"}, "controller": {"name": "reflex"}}
    ).episode_config()
    r = episode.run(episode.replace(cfg, duration=4.0), seeds=[0, 1])
    # it walks: the differential gate opens, both legs step, nobody falls
    assert (r.metrics["steps"] >= 2).all() and not r.metrics["fell"].any()
    assert list(r.metrics["error"]) == ["", ""]


def test_run_and_list_commands_name_the_plugin(site, tmp_path):
    install_example(site)
    out = tmp_path / "run"
    p = khr3hv(
        "run", "--controller", "reflex", "--duration", "1", "--no-plots",
        "--quiet", "--out", str(out), cwd=tmp_path,
    )  # fmt: skip
    assert p.returncode == 0, p.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["scenario"]["controller"]["name"] == "reflex" and s["error"] is None
    # the plugin's own state is in the recording, one series per number
    from khr3hv import recording

    df = recording.read_frame(out / "recording.rrd")
    for k in ("reflex_left", "reflex_right"):
        v = df[f"/controller/{k}:Scalars:scalars"].dropna()
        assert len(v) >= 90 and all(0 <= x[0] <= 0.004 for x in v)
    p = khr3hv("list", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    rows = [line.split() for line in p.stdout.splitlines()]
    assert ["reflex", "khr3hv-reflex", "(khr3hv_reflex:Reflex)"] in rows
    assert ["ridges", "khr3hv-reflex", "(khr3hv_reflex:Ridges)"] in rows
    assert ["table2", "built-in"] in rows


SWEEP = """
episodes_per_point = 1
[base]
terrain = "smooth-hard"
controller.name = "reflex"
run.duration = 2.5
[grid]
controller.v_margin = [0.15, 0.25]
"""


@pytest.mark.slow  # ~30 s, mostly starting Ray
def test_two_point_sweep_on_threads_and_ray(site, tmp_path):
    import tomllib as toml

    install_example(site)
    p = sweep.plan(toml.loads(SWEEP), base_dir=tmp_path)
    assert [e.config.controller for e in p.episodes] == ["reflex", "reflex"]
    assert [e.config.controller_config.v_margin for e in p.episodes] == [0.15, 0.25]
    local = sweep.run_sweep(p, tmp_path / "local", threads=1, progress=False)
    import ray  # in the test extra: missing, the test fails

    ray.init(
        num_cpus=2, include_dashboard=False, log_to_driver=False,
        _node_ip_address="127.0.0.1",
    )  # fmt: skip
    try:
        # the workers are other processes: they find the plugin themselves
        far = sweep.run_sweep(
            p, tmp_path / "ray", threads=1, backend="ray", progress=False
        )
    finally:
        ray.shutdown()
    for res in (local, far):
        t = res["episodes"].to_pydict()
        assert t["controller.v_margin"] == [0.15, 0.25] and t["error"] == ["", ""]
        assert min(t["steps"]) >= 1
    np.testing.assert_equal(local["episodes"].to_pydict(), far["episodes"].to_pydict())


def test_walk_environment_takes_the_plugin_as_its_policy(site):
    from khr3hv import envs

    install_example(site)
    env = envs.load("walk", terrain="smooth-hard", seed=0, duration=0.5)
    policy = envs.ControllerPolicy(env, "reflex")
    ts = env.reset()
    for _ in range(30):
        ts = env.step(policy(ts))
    assert np.isfinite(ts.observation["foot_volts"]).all()
    assert policy.ctl.name == "reflex"


BROKEN = {"kh_broken": "import numpy\nimport no_such_module_here\n"}
TAKEN = {
    "kh_taken": """
    from khr3hv import controllers
    from khr3hv.controllers import Table2, Table2Config

    @controllers.register("table2", Table2Config)
    class Mine(Table2):
        pass
    """
}


def test_broken_and_duplicate_plugins_get_one_line(site, tmp_path, capsys):
    install(site, "kh-broken", BROKEN, {"khr3hv.controllers": {"bad": "kh_broken:X"}})
    install(
        site, "kh-taken", TAKEN, {"khr3hv.controllers": {"table2": "kh_taken:Mine"}}
    )
    # naming the broken one: one line with its package and entry point
    code = cli.main(["run", "--controller", "bad", "--duration", "0.1", "--no-rerun"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1
    assert "package 'kh-broken', entry point bad = 'kh_broken:X'" in err[0]
    assert "ModuleNotFoundError" in err[0] and err[0].startswith("khr3hv run: error:")
    # the built-ins keep working: table2 is still the built-in
    assert controllers.controller_class("table2") is controllers.Table2
    code = cli.main(
        [*QUICK_RUN, "--out", str(tmp_path / "ok")]
    )  # fmt: skip
    assert code == 0
    capsys.readouterr()
    # `list` names both, one line each, and exits 2
    assert cli.main(["list"]) == 2
    err = [e for e in capsys.readouterr().err.splitlines() if "error" in e]
    assert len(err) == 2
    assert "already registered by khr3hv.controllers.table2" in err[1]
    assert "package 'kh-taken', entry point table2 = 'kh_taken:Mine'" in err[1]


FAULTY = {
    "kh_faulty": """
    from dataclasses import dataclass

    import numpy as np

    from khr3hv import controllers, robot

    @dataclass(kw_only=True, frozen=True)
    class FaultyConfig:
        fail_at: float = 0.2  # [s]
        shape_fault: bool = False

    @controllers.register("faulty", FaultyConfig)
    class Faulty:
        def __init__(self, *, nsim, config):
            self.nsim, self.config = nsim, config

        def reset(self):
            return np.zeros((self.nsim, len(robot.ACTUATOR_NAMES)))

        def step(self, v_adc, t, imu=None):
            if t >= self.config.fail_at:
                if self.config.shape_fault:
                    return np.zeros(3)
                raise RuntimeError("my bug")
            return self.reset()

        def state(self):
            return {}
    """
}


def test_a_plugin_controller_that_raises_fails_its_runs_not_the_batch(
    site, tmp_path, capsys
):
    install(
        site,
        "kh-faulty",
        FAULTY,
        {"khr3hv.controllers": {"faulty": "kh_faulty:Faulty"}},
    )
    cfg = episode.EpisodeConfig(controller="faulty", duration=1.0)
    r = episode.run(cfg, seeds=[0, 1])
    assert r.metrics["diverged"].all()
    assert set(r.metrics["error"]) == {
        "controller 'faulty' raised RuntimeError: my bug"
    }
    r = episode.run(
        episode.replace(cfg, controller_config={"shape_fault": True}), seeds=[0]
    )
    assert (
        "returned targets of shape (3,); expected (nsim, nu) = (1, 17)"
        in (r.metrics["error"][0])
    )
    # in a sweep, the rows carry the error; the run command writes what it
    # has and says why it stopped, in one line, exit 1
    spec = tomllib.loads('[base]\ncontroller.name = "faulty"\nrun.duration = 0.5\n')
    t = sweep.run_sweep(
        sweep.plan(spec, base_dir=tmp_path), tmp_path / "sw", progress=False
    )["episodes"].to_pydict()
    assert t["diverged"] == [True] and "my bug" in t["error"][0]
    out = tmp_path / "run"
    code = cli.main(
        ["run", "--controller", "faulty", "--duration", "0.5", "--no-rerun",
         "--quiet", "--out", str(out)]
    )  # fmt: skip
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 1 and err[-1].startswith("khr3hv run: error: controller 'faulty'")
    assert json.loads((out / "summary.json").read_text())["error"].endswith("my bug")


def test_reproduce_compares_an_installed_controller(site, tmp_path, capsys):
    from khr3hv import paper

    install_example(site)
    install(
        site,
        "kh-faulty",
        FAULTY,
        {"khr3hv.controllers": {"faulty": "kh_faulty:Faulty"}},
    )
    # with and without the balance layer where the config has one
    assert paper.combinations(["table2", "reflex", "faulty"]) == [
        ("table2", "none"), ("table2", "imu"),
        ("reflex", "none"), ("reflex", "imu"),
        ("faulty", "none"),
    ]  # fmt: skip
    size = paper.Size(
        seeds=1, duration=1.0, rough_seeds=1, rough_duration=1.0,
        amplitudes=(0.0,), static_points=2,
    )  # fmt: skip
    runner = paper.Runner(size.seconds_with(["reflex"]))
    rate = paper.roughness(runner, size, controllers=["reflex"])
    assert list(rate) == [("reflex", "none"), ("reflex", "imu")]
    assert runner.done == pytest.approx(2.0)  # 2 combinations x 1 seed x 1 s
    paper.fig_roughness(tmp_path / "r.png", [0.0], rate, 1, 1.0)
    assert (tmp_path / "r.png").stat().st_size > 0
    code = cli.main(["reproduce", "--quick", "--controller", "nope", "--out", "x"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "unknown controller 'nope'" in err[0]
