"""Scenario resolution: defaults, TOML tables, option precedence, and a
clear error naming every bad option or field."""

import math

import pytest

from khr3hv.cli import build_parser
from khr3hv.scenario import ScenarioError, load_toml, resolve


def _toml(tmp_path, text, name="s.toml"):
    p = tmp_path / name
    p.write_text(text)
    return load_toml(p)


def test_defaults():
    sc = resolve()
    assert sc.name == "smooth-hard-table2-s0"
    assert sc.seed == 0
    assert sc.config.duration == 10.0
    assert sc.config.controller == "table2"
    assert sc.config.controller_config.v_ref == 0.75
    r = sc.resolved
    assert r["terrain"]["label"] == "smooth-hard"
    assert r["terrain"]["kind"] == "flat" and r["terrain"]["stiffness"] == 1e5
    assert r["controller"]["name"] == "table2"
    assert r["adc"]["period"] == 0.01
    assert r["run"] == {
        "duration": 10.0,
        "seed": 0,
        "perturb_xy": 0.002,
        "perturb_yaw": 0.02,
        "vary_terrain_seed": True,
    }


def test_options_override_toml(tmp_path):
    d = _toml(
        tmp_path,
        'terrain = "smooth-soft"\n[controller]\nv_ref = 0.7\nn_steps = 3\n'
        "[adc]\nnoise = 0.005\n[run]\nduration = 4.0\nseed = 3\n",
    )
    sc = resolve(d)
    assert sc.name == "smooth-soft-table2-s3"
    assert sc.config.controller_config.n_steps == 3
    assert sc.config.adc.noise == 0.005
    sc = resolve(d, terrain="non-smooth-hard", duration=1.5, seed=4, v_ref=0.8)
    assert sc.name == "non-smooth-hard-table2-s4"
    assert sc.config.duration == 1.5 and sc.seed == 4
    assert sc.config.controller_config.v_ref == 0.8
    assert sc.config.controller_config.n_steps == 3  # kept from the file
    assert sc.resolved["terrain"]["seed"] == 4  # the episode seed seeds terrain


def test_terrain_table_and_file(tmp_path):
    d = _toml(tmp_path, '[terrain]\npreset = "smooth-soft"\nstiffness = 8000.0\n')
    sc = resolve(d)
    assert sc.resolved["terrain"]["stiffness"] == 8000.0
    assert sc.resolved["terrain"]["label"] == "smooth-soft-custom"
    (tmp_path / "ground.toml").write_text('kind = "flat"\nstiffness = 2e4\n')
    d = _toml(tmp_path, 'terrain = "ground.toml"\n')  # relative to the file
    sc = resolve(d)
    assert sc.resolved["terrain"]["stiffness"] == 2e4
    assert sc.name.startswith("ground-")


def test_examples_resolve():
    from pathlib import Path

    files = sorted(Path(__file__).parents[1].glob("examples/scenarios/*.toml"))
    assert files
    for f in files:
        sc = resolve(load_toml(f))
        assert sc.config.duration > 0


@pytest.mark.parametrize(
    "text, words",
    [
        ("durration = 3\n", ["durration", "allowed"]),
        ("[run]\ndurration = 3\n", ["[run]", "durration", "duration"]),
        ("[run]\nduration = -1\n", ["duration", "(0, 3600]"]),
        ("[run]\nduration = 'x'\n", ["duration"]),
        ("[run]\nseed = 1.5\n", ["seed", "integer"]),
        ("[run]\nseed = -1\n", ["seed", "[0, 2147483647]"]),
        ("[run]\nvary_terrain_seed = 1\n", ["vary_terrain_seed", "true or false"]),
        ("[run]\nperturb_xy = 1.0\n", ["perturb_xy"]),
        ("terrain = 'nowhere'\n", ["terrain", "nowhere", "smooth-hard"]),
        ("terrain = 'missing.toml'\n", ["missing.toml", "does not exist"]),
        ("[terrain]\npreset = 'smooth-hard'\nstiffness = 1\n", ["stiffness"]),
        ("[terrain]\nkind = 'flat'\nbogus = 1\n", ["bogus"]),
        ("[sensor]\npreset = 'x'\n", ["[sensor] preset", "a201-khr3hv"]),
        ("[sensor]\npads = 'three'\n", ["pads", "quad"]),
        ("[sensor]\ngain = 1\n", ["gain", "pads"]),
        ("[controller]\nname = 'nope'\n", ["[controller] name", "table2"]),
        ("[controller]\nv_reff = 0.7\n", ["v_reff", "v_ref"]),
        ("[controller]\nv_ref = 9.0\n", ["v_ref", "(0, 5)"]),
        ("[adc]\nbits = 0\n", ["[adc]", "bits"]),
        ("[adc]\nrate = 1\n", ["[adc]", "rate", "period"]),
        ("[adc]\nperiod = 0.0105\n", ["period", "timestep"]),
        ("run = 3\n", ["[run]", "table"]),
        ("name = 'a/b'\n", ["name", "'/'"]),
        ("[run\n", ["malformed TOML"]),
    ],
)
def test_bad_toml_field_is_named(tmp_path, text, words):
    with pytest.raises(ScenarioError) as e:
        resolve(_toml(tmp_path, text))
    msg = str(e.value)
    assert msg.startswith("s.toml: ")
    for w in words:
        assert w in msg, (w, msg)


@pytest.mark.parametrize(
    "opts, words",
    [
        ({"terrain": "moon"}, ["--terrain", "moon"]),
        ({"controller": "pid"}, ["--controller", "pid", "open-loop"]),
        ({"duration": 0.0}, ["--duration", "(0, 3600]"]),
        ({"duration": math.inf}, ["--duration"]),
        ({"seed": -2}, ["--seed", "[0, 2147483647]"]),
        ({"v_ref": 5.5}, ["--v-ref", "(0, 5)"]),
        ({"sensor": "x"}, ["--sensor"]),
        ({"pads": "two"}, ["--pads"]),
    ],
)
def test_bad_option_is_named(opts, words):
    with pytest.raises(ScenarioError) as e:
        resolve(**opts)
    for w in words:
        assert w in str(e.value), (w, str(e.value))


def test_missing_scenario_file(tmp_path):
    with pytest.raises(ScenarioError, match="does not exist"):
        load_toml(tmp_path / "no.toml")


def test_parser():
    p = build_parser()
    a = p.parse_args(["run"])
    assert a.scenario is None and a.terrain is None and not a.no_rerun
    a = p.parse_args(
        [
            "run",
            "x.toml",
            "--terrain",
            "smooth-soft",
            "--controller",
            "open-loop",
            "--duration",
            "2",
            "--seed",
            "3",
            "--v-ref",
            "0.7",
            "--out",
            "o",
            "--no-rerun",
            "--force",
            "--connect",
            "rerun+http://127.0.0.1:9876/proxy",
        ]
    )
    assert (a.scenario, a.terrain, a.controller) == (
        "x.toml",
        "smooth-soft",
        "open-loop",
    )
    assert (a.duration, a.seed, a.v_ref, a.out) == (2.0, 3, 0.7, "o")
    assert a.no_rerun and a.force and a.connect.startswith("rerun+http")
    a = p.parse_args(["inspect", "r.rrd", "--plots", "d"])
    assert a.recording == "r.rrd" and a.plots == "d"


@pytest.mark.parametrize(
    "argv, word", [(["--seed", "x"], "--seed"), (["--duration", "long"], "--duration")]
)
def test_parser_rejects_non_numbers(capsys, argv, word):
    with pytest.raises(SystemExit) as e:
        build_parser().parse_args(["run", *argv])
    assert e.value.code == 2
    assert word in capsys.readouterr().err


def test_name_option_and_bad_name():
    assert resolve(name="mine").name == "mine"
    assert resolve(name="mine").resolved["name"] == "mine"
    for bad in ("", "a/b", ".hidden"):
        with pytest.raises(ScenarioError, match="--name"):
            resolve(name=bad)


def test_fitted_sensor_toml_is_used(tmp_path):
    (tmp_path / "mine.toml").write_text('[sensor]\nbase = "a201-khr3hv"\npi = 1.2e-6\n')
    d = _toml(tmp_path, '[sensor]\npreset = "mine.toml"\n')
    sc = resolve(d)
    assert sc.config.sensor.pi == 1.2e-6
    assert sc.resolved["sensor"]["params"]["pi"] == 1.2e-6
    with pytest.raises(ScenarioError, match="--sensor"):
        resolve(sensor=str(tmp_path / "absent.toml"))
    (tmp_path / "bad.toml").write_text("[sensor]\npi = -1\n")
    with pytest.raises(ScenarioError, match="pi = -1 is out of range"):
        resolve(sensor=str(tmp_path / "bad.toml"))


def test_a_heightmap_file_as_a_preset_keeps_its_image(tmp_path, monkeypatch):
    """A terrain file used as a preset with fields changed: its image stays
    where that file put it, from any working directory."""
    import numpy as np

    d = tmp_path / "sc"
    d.mkdir()
    np.save(d / "hm.npy", np.zeros((8, 8)))
    (d / "hm.toml").write_text('kind = "heightmap"\npath = "hm.npy"\n')
    (d / "b.toml").write_text('[terrain]\npreset = "hm.toml"\nheight_scale = 0.5\n')
    monkeypatch.chdir(tmp_path)
    sc = resolve(load_toml(d / "b.toml"))
    t = sc.config.terrain
    assert t.height_scale == 0.5 and t.resolved_path().resolve() == d / "hm.npy"


def test_execute_warns_instead_of_printing(tmp_path, capsys):
    """What execute has to say comes as warnings (`khr3hv run` prints them),
    not as lines on stderr from the library."""
    import warnings

    from khr3hv.scenario import RunNote, execute

    sc = resolve(duration=0.05)
    out = tmp_path / "run"
    kw = {"rerun": False, "plots": False, "force": True}
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # nothing to say on a first run
        execute(sc, out, **kw)
    with pytest.warns(RunNote, match="--force: replacing the earlier run in"):
        execute(sc, out, **kw)
    assert capsys.readouterr().err == ""
