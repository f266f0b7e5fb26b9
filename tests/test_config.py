"""khr3hv.config: one scenario configuration read by one loader. Every field
appears in the scenario file, the sweep, the walk environment and the `run`
flags because each is made from it; the same value gets the same verdict in
all of them."""

import dataclasses
import math
from pathlib import Path

import pytest

from khr3hv import config, envs, episode, sweep
from khr3hv.cli import build_parser
from khr3hv.scenario import ScenarioError, options, resolve

RUN_FIELDS = [f.name for f in dataclasses.fields(config.RunConfig)]
EPISODE_FIELDS = [f.name for f in dataclasses.fields(config.EpisodeFields)]


def _flag_args(name: str, value) -> list[str]:
    flag = "--" + name.replace("_", "-")
    if isinstance(value, bool):
        return [flag if value else "--no-" + flag[2:]]
    return [flag, str(value)]


def _other(name: str):
    """A valid value of run field `name` that is not its default."""
    return {
        "duration": 0.5,
        "seed": 7,
        "perturb_xy": 0.01,
        "perturb_yaw": 0.3,
        "vary_terrain_seed": False,
    }[name]


def test_every_run_field_has_a_known_other_value():
    # the test below covers every field: a new one must be added here too
    assert set(RUN_FIELDS) == {
        "duration",
        "seed",
        "perturb_xy",
        "perturb_yaw",
        "vary_terrain_seed",
    }
    assert set(EPISODE_FIELDS) == set(RUN_FIELDS) - {"seed"}


@pytest.mark.parametrize("name", RUN_FIELDS)
def test_a_run_field_appears_everywhere(name, tmp_path):
    v = _other(name)
    # the scenario file
    toml = tmp_path / "s.toml"
    toml.write_text(f"[run]\n{name} = {str(v).lower()}\n")
    from khr3hv.scenario import load_toml

    sc = resolve(load_toml(toml))
    assert getattr(sc.spec.run, name) == v and sc.resolved["run"][name] == v
    # the run command's flag, made from the field
    args = build_parser().parse_args(["run", *_flag_args(name, v)])
    assert getattr(args, name) == v
    assert getattr(resolve(**{name: v}).spec.run, name) == v
    assert options()[name].path == f"run.{name}"
    # a sweep's base and its swept fields
    assert f"run.{name}" in config.paths()
    p = sweep.plan({"base": {"run": {name: v}}})
    q = sweep.plan({"grid": {"run": {name: [v]}}})
    for e in (p.episodes[0], q.episodes[0]):
        got = e.seed if name == "seed" else getattr(e.config, name)
        assert got == v
    # the episode batch and the walk environment (the seed is theirs to pass)
    if name != "seed":
        assert getattr(sc.config, name) == v
        assert name in {f.name for f in dataclasses.fields(episode.EpisodeConfig)}
        cfg = envs.WalkConfig(**{name: v})
        assert getattr(cfg, name) == v
        assert getattr(cfg.episode_config(), name) == v


@pytest.mark.parametrize(
    ("name", "bad"),
    [
        ("perturb_yaw", math.pi + 0.1),
        ("perturb_xy", 0.06),
        ("duration", 0.0),
        ("duration", 0.015),
    ],
)
def test_one_verdict_everywhere(name, bad):
    """A value refused by one entry point is refused by all, with the same
    words (the limits are written once)."""
    lim = config.limit(config.RunConfig, name)
    msgs = []
    with pytest.raises(ScenarioError) as e:
        resolve(**{name: bad})
    msgs.append(str(e.value))
    with pytest.raises(sweep.SpecError) as e:
        sweep.plan({"grid": {"run": {name: [bad]}}})
    msgs.append(str(e.value))
    with pytest.raises(envs.EnvConfigError) as e:
        envs.load("walk", **{name: bad})
    msgs.append(str(e.value))
    point = f" (point {{'run.{name}': {bad!r}}})"
    assert msgs[1].endswith(point), msgs[1]
    msgs[1] = msgs[1].removesuffix(point)
    for m in msgs:
        assert f"= {bad!r} is out of range: must be " in m, m
        if bad != 0.015:
            assert m.endswith(f"must be {lim.words()}"), m
        else:
            assert "whole number of control periods" in m, m
    assert msgs[0].startswith("--" + name.replace("_", "-"))
    assert msgs[1].startswith(f"run.{name} = ")
    assert msgs[2].startswith(name)


def test_the_top_of_each_range_is_accepted_everywhere():
    resolve(perturb_yaw=math.pi, perturb_xy=0.05)
    sweep.plan({"base": {"run": {"perturb_yaw": math.pi, "perturb_xy": 0.05}}})
    envs.WalkConfig(perturb_yaw=math.pi, perturb_xy=0.05)
    episode.EpisodeConfig(perturb_yaw=math.pi, perturb_xy=0.05)


def test_every_section_field_is_sweepable_and_named_by_its_section():
    from khr3hv import controllers, sensor
    from khr3hv.mcu import ADCConfig

    paths = config.paths()
    assert len(paths) == len(set(paths))
    for cls, section in (
        (sensor.SensorParams, "sensor"),
        (ADCConfig, "adc"),
        (controllers.Table2Config, "controller"),
        (controllers.OpenLoopConfig, "controller"),
        (config.RunConfig, "run"),
    ):
        for f in dataclasses.fields(cls):
            assert f"{section}.{f.name}" in paths
    for p in ("terrain.preset", "terrain.stiffness", "sensor.pads", "controller.name"):
        assert p in paths


def test_a_scenario_file_takes_what_a_sweep_base_takes(tmp_path):
    """The same tables load the same configuration through both."""
    tables = {
        "terrain": {"preset": "non-smooth-soft", "damping": 321.0},
        "sensor": {"preset": "a201-khr3hv", "pads": "quad", "pi": 1.5e-6},
        "controller": {"name": "table2", "v_ref": 0.7},
        "adc": {"noise": 0.004},
        "run": {"duration": 0.5, "seed": 3, "perturb_xy": 0.01},
    }
    sc = resolve(dict(tables))
    p = sweep.plan({"base": tables})
    assert p.episodes[0].config == sc.config
    assert p.episodes[0].seed == sc.seed == 3
    assert sc.config.sensor.pi == 1.5e-6 and sc.config.pads == "quad"
    assert sc.config.terrain.damping == 321.0


def test_merge_sets_a_field_or_replaces_a_section():
    base = {"terrain": "smooth-soft", "controller": {"name": "table2", "n_steps": 3}}
    m = config.merge(base, {"terrain.stiffness": 8e3, "controller.v_ref": 0.7})
    assert m["terrain"] == {"preset": "smooth-soft", "stiffness": 8e3}
    assert m["controller"] == {"name": "table2", "n_steps": 3, "v_ref": 0.7}
    assert config.merge(base, {"terrain": "smooth-hard"})["terrain"] == "smooth-hard"
    assert base["terrain"] == "smooth-soft"  # not changed in place


def test_errors_name_the_label_or_the_table():
    with pytest.raises(config.ConfigError, match=r"^--seed = -1 is out of range"):
        config.load({}, {"run.seed": -1}, labels={"run.seed": "--seed"})
    with pytest.raises(config.ConfigError, match=r"^f\.toml: \[run\] seed = -1"):
        config.load({"run": {"seed": -1}}, where="f.toml: ")
    with pytest.raises(config.ConfigError, match=r"^\[base\.adc\] bits = 0"):
        config.load({"adc": {"bits": 0}}, table="base.")
    with pytest.raises(config.ConfigError, match=r"belongs in \[run\]"):
        config.load({"duration": 1.0})
    with pytest.raises(config.ConfigError, match="unknown field 'name'"):
        config.load({"name": "x"}, allow_name=False)


def test_scenario_config_is_frozen_and_describes_itself():
    sc = config.load({"run": {"seed": 2}, "terrain": "non-smooth-hard"})
    with pytest.raises(dataclasses.FrozenInstanceError):
        sc.run = None
    with pytest.raises(dataclasses.FrozenInstanceError):
        sc.run.seed = 3
    d = sc.describe()
    assert d["name"] == "non-smooth-hard-table2-s2"
    assert d["terrain"]["seed"] == 2  # the terrain simulated: seeded by the run
    assert d["run"] == dataclasses.asdict(sc.run)
    assert d["controller"]["name"] == "table2" and d["controller"]["v_ref"] == 0.75


def _field_types() -> dict[str, str]:
    """section.field -> the annotation of every dataclass field behind it."""
    from khr3hv import controllers, imu, mcu, sensor, terrains

    classes = {
        "terrain": list(terrains.KINDS.values()),
        "sensor": [sensor.SensorParams],
        "controller": [controllers.config_class(n) for n in controllers.names()],
        "adc": [mcu.ADCConfig],
        "imu": [imu.IMUConfig],
        "run": [config.RunConfig],
    }
    out = {}
    for sec, cls_list in classes.items():
        for cls in cls_list:
            for f in dataclasses.fields(cls):
                t = f.type if isinstance(f.type, str) else f.type.__name__
                out.setdefault(f"{sec}.{f.name}", t)
    return out


def test_every_field_declares_its_limit_and_numbers_their_unit():
    types = _field_types()
    named = {"terrain.preset", "terrain.kind", "sensor.preset", "sensor.pads"}
    named.add("controller.name")
    undeclared = [p for p in config.paths() if config.field_limit(p) is None]
    assert sorted(undeclared) == sorted(named)
    numeric = [p for p in config.paths() if types.get(p) in ("float", "int")]
    # counts, seeds and ratios have no unit; every other number names one
    unitless = {"terrain.count", "terrain.seed", "run.seed", "adc.bits", "imu.bits"}
    unitless |= {"imu.scale_error", "controller.gate_from", "controller.n_steps"}
    unitless |= {"controller.gate_samples", "controller.roughness_decay"}
    assert {p for p in numeric if config.unit(p) == "1"} == unitless
    assert all(config.field_limit(p).help for p in config.paths() if p not in named)
    assert config.unit("sensor.ks") == "N/m" and config.unit("adc.period") == "s"
    assert config.axis_label("terrain.stiffness") == "terrain.stiffness [N/m]"
    assert config.axis_label("run.seed") == "run.seed"


def test_the_field_page_is_the_declarations():
    import importlib.util

    path = Path(__file__).parents[1] / "scripts" / "fields_doc.py"
    spec = importlib.util.spec_from_file_location("fields_doc", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert mod.PAGE.read_text() == mod.text(), "run python scripts/fields_doc.py"
    # every field a sweep may set is on the page, under its section
    page = mod.PAGE.read_text()
    for p in config.paths():
        section, _, name = p.partition(".")
        if config.field_limit(p) is not None and name != "base_dir":
            assert f"| `{name}` |" in page, p


def test_the_cli_page_quotes_the_declared_ranges():
    import re

    page = (Path(__file__).parents[1] / "docs" / "cli.md").read_text().splitlines()
    flags = {
        "--duration": "run.duration",
        "--seed": "run.seed",
        "--perturb-xy": "run.perturb_xy",
        "--perturb-yaw": "run.perturb_yaw",
        "--v-ref": "controller.v_ref",
    }
    for flag, path in flags.items():
        row = next(
            r for r in page if r.startswith("|") and f"`{flag} " in r.split("|")[1]
        )
        words = config.field_limit(path).words()
        assert re.search(r"[\[(][^\])]*[\])]", words)[0] in row, (flag, words)
