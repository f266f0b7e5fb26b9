"""The scenario configuration: one nested, frozen description of an episode
(terrain, sensor, controller, ADC, run) with one loader that validates it.

A scenario file's tables, a sweep's base and swept fields, the `walk`
environment's options and the `run` command's flags are all read by `load`,
and the fields each accepts come from the dataclasses here and in the
sections' own modules (terrains, sensor.SensorParams, the controllers'
configs, mcu.ADCConfig, imu.IMUConfig):

    [terrain]    preset = NAME or FILE.toml (or kind = ...), then its fields
    [sensor]     preset = NAME or FILE.toml, pads = "single" | "quad",
                 then SensorParams fields
    [controller] name = "table2", then the controller config's fields
    [adc]        ADCConfig fields
    [imu]        IMUConfig fields (the torso IMU)
    [run]        RunConfig fields (duration, seed, perturbations, ...)
"""

from __future__ import annotations

import copy
import dataclasses
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from khr3hv import fields
from khr3hv._native import DEFAULT_PRESET
from khr3hv.fields import ConfigError, Limit, check, did_you_mean, field, limit
from khr3hv.imu import IMUConfig
from khr3hv.mcu import ADCConfig

SECTIONS = ("terrain", "sensor", "controller", "adc", "imu", "run")
PADS = ("single", "quad")
# a section given as a string names this field of it: terrain = "smooth-hard"
SHORTHAND = {"terrain": "preset", "sensor": "preset", "controller": "name"}
DEFAULT_CONTROLLER = "table2"
SEED_MAX = 2**31 - 1


@dataclass(kw_only=True, frozen=True)
class EpisodeFields:
    """The [run] fields every episode of a batch shares: duration [s];
    perturb_xy [m] and perturb_yaw [rad], the initial torso offset and heading
    drawn uniformly in +-these from the episode seed; vary_terrain_seed: the
    episode seed also seeds generated terrain (rough height fields)."""

    duration: float = field(
        10.0, Limit(float, 0.0, 3600.0, lo_open=True, unit="s", help="simulated time")
    )
    perturb_xy: float = field(
        0.002, Limit(float, 0.0, 0.05, unit="m", help="initial torso offset, +-")
    )
    perturb_yaw: float = field(
        0.02, Limit(float, 0.0, math.pi, unit="rad", help="initial heading, +-")
    )
    vary_terrain_seed: bool = field(
        True, Limit(bool, help="the episode seed also seeds generated terrain")
    )

    def __post_init__(self) -> None:
        check(self, f"{type(self).__name__}.")


@dataclass(kw_only=True, frozen=True)
class EpisodeConfig(EpisodeFields):
    """One batch of episodes: the run fields of khr3hv.config.EpisodeFields
    (duration [s], perturb_xy [m], perturb_yaw [rad], vary_terrain_seed),
    checked at construction, and

    terrain: a preset name, .toml path or Terrain, or one per episode.
    controller / controller_config: a registered controller and its config
      (None: defaults; a dict: fields).
    adc: the MCU's ADC (its period is the control period).
    imu: the torso IMU the MCU reads at the same period (khr3hv.imu).
    sensor: preset name or SensorParams; pads ("single" or "quad": summed
      per foot).
    """

    terrain: Any = "smooth-hard"
    controller: str = "table2"
    controller_config: Any = None
    adc: ADCConfig = dataclasses.field(default_factory=ADCConfig)
    imu: IMUConfig = dataclasses.field(default_factory=IMUConfig)
    sensor: Any = DEFAULT_PRESET
    pads: str = "single"


@dataclass(kw_only=True, frozen=True)
class RunConfig(EpisodeFields):
    """[run]: the episode fields and the episode's seed."""

    # numpy's and Parquet's integers hold it, and a sweep's seeds s + j too
    seed: int = field(0, Limit(int, 0, SEED_MAX, help="episode seed"))


def check_ticks(duration: float, period: float, name: str = "duration") -> None:
    """An episode steps whole control periods: any other duration would be
    simulated rounded, so it is an error."""
    n = round(duration / period)
    if n < 1 or abs(n * period - duration) > 1e-9:
        raise ConfigError(
            f"{name} = {duration!r} is out of range: must be a whole number of control "
            f"periods (adc period {period:g} s), e.g. {max(n, 1) * period:g}"
        )


@dataclass(kw_only=True, frozen=True)
class TerrainConfig:
    """label: how runs name it (the preset, a file's stem, or the kind)."""

    label: str
    ground: Any  # terrains.Terrain


@dataclass(kw_only=True, frozen=True)
class SensorConfig:
    """preset: the name or .toml file it came from; params: the resolved
    sensor.SensorParams; pads: "single" or "quad" (summed per foot)."""

    preset: str
    pads: str
    params: Any


@dataclass(kw_only=True, frozen=True)
class ControllerConfig:
    """name: a registered controller; params: its config dataclass."""

    name: str
    params: Any


@dataclass(kw_only=True, frozen=True)
class ScenarioConfig:
    """One scenario, every section resolved and checked."""

    name: str
    terrain: TerrainConfig
    sensor: SensorConfig
    controller: ControllerConfig
    adc: ADCConfig
    imu: IMUConfig
    run: RunConfig

    def episode_config(self) -> EpisodeConfig:
        """The EpisodeConfig that runs it (khr3hv.episode.run)."""
        return EpisodeConfig(
            terrain=self.terrain.ground,
            controller=self.controller.name,
            controller_config=self.controller.params,
            adc=self.adc,
            imu=self.imu,
            sensor=self.sensor.params,
            pads=self.sensor.pads,
            **episode_fields(self.run),
        )

    def describe(self) -> dict:
        """Every resolved field, as summary.json and recordings keep it."""
        from khr3hv import terrains

        g = self.terrain.ground
        if self.run.vary_terrain_seed:
            g = terrains.replace(g, seed=self.run.seed)
        return {
            "name": self.name,
            "terrain": {"label": self.terrain.label, **g.metadata()},
            "sensor": {
                "preset": self.sensor.preset,
                "pads": self.sensor.pads,
                "params": dataclasses.asdict(self.sensor.params),
            },
            "controller": {
                "name": self.controller.name,
                **dataclasses.asdict(self.controller.params),
            },
            "adc": dataclasses.asdict(self.adc),
            "imu": dataclasses.asdict(self.imu),
            "run": dataclasses.asdict(self.run),
        }


def episode_fields(obj: Any) -> dict:
    """obj's EpisodeFields values by name (a RunConfig, WalkConfig, ...)."""
    return {f.name: getattr(obj, f.name) for f in dataclasses.fields(EpisodeFields)}


# -- field lists -------------------------------------------------------------


def section_classes(section: str) -> list[tuple[str, type]]:
    """(name, dataclass) of each class whose fields a section's table takes:
    one per terrain kind and per controller, else one. Imports only what
    the section needs (`khr3hv run --help` reads the controller's)."""
    if section == "terrain":
        from khr3hv import terrains

        return sorted(terrains.kinds().items())
    if section == "controller":
        from khr3hv import controllers

        return [(n, controllers.config_class(n)) for n in controllers.names()]
    if section == "sensor":
        from khr3hv import sensor

        return [(section, sensor.SensorParams)]
    one = {"adc": ADCConfig, "imu": IMUConfig, "run": RunConfig}
    if section not in one:
        raise KeyError(section)
    return [(section, one[section])]


def section_fields(section: str) -> list[str]:
    """The fields a section's table accepts, in a stable order."""
    names = {n: None for _, cls in section_classes(section) for n in _names(cls)}
    # base_dir is where a heightmap's image path is resolved from: set by the
    # loader from the file that names it, not a field to give
    names.pop("base_dir", None)
    if section == "terrain":
        return ["preset", "kind", *sorted(names)]
    if section == "controller":
        return ["name", *sorted(names)]
    if section == "sensor":
        return ["preset", "pads", *names]
    return list(names)


def field_limit(path: str) -> Limit | None:
    """The declared Limit of section.field (the first class of the section
    that declares it), or None for a field without one (preset, name)."""
    section, _, name = path.partition(".")
    for _, cls in section_classes(section):
        lim = fields.limits(cls).get(name)
        if lim is not None:
            return lim
    return None


def fields_markdown() -> str:
    """Every configurable field, a table per section, as docs/fields.md shows
    them: generated from the declarations of the package's own classes (an
    installed plugin's are not the package's). Where a section has one class per
    terrain kind or controller, the fields they all declare alike come first,
    then each class's own."""
    out = ["## Fields that name something", "", *_named_fields(), ""]
    for section in SECTIONS:
        classes = [
            (n, c)
            for n, c in section_classes(section)
            if fields.limits(c) and c.__module__.startswith("khr3hv.")  # no plugin
        ]
        common = set.intersection(*(set(fields.limits(c).items()) for _, c in classes))
        shared = {n for n, _ in common} - {"base_dir"}
        if len(classes) > 1 and shared:
            head = f"## `[{section}]`, every {section.replace('terrain', 'kind')}"
            out += [head, "", fields.markdown_table(classes[0][1], shared), ""]
        for name, cls in classes:
            own = set(fields.limits(cls)) - {"base_dir"}
            if len(classes) > 1:
                own -= shared
                if not own:
                    continue
                head = f"## `[{section}]`, {_OF[section]} `{name}`"
            else:
                head = f"## `[{section}]`"
            out += [head, "", fields.markdown_table(cls, own), ""]
    return "\n".join(out)


def _named_fields() -> list[str]:
    """The table of the fields that name a preset, a kind, a controller or a
    pad layout: the package's own choices (plugins add theirs)."""
    from khr3hv import controllers, sensor, terrains

    def own(names, cls_of):
        return [n for n in names if cls_of(n).__module__.startswith("khr3hv.")]

    kinds = own(sorted(terrains.kinds()), terrains.kinds().get)
    ctls = own(controllers.names(), controllers.config_class)
    rows = [
        (
            "terrain",
            "preset",
            "smooth-hard",
            f"a .toml file or one of {terrains.names()}",
        ),
        ("terrain", "kind", "", f"instead of a preset, one of {kinds}"),
        (
            "sensor",
            "preset",
            DEFAULT_PRESET,
            f"a .toml file or one of {sorted(sensor.PRESETS)}",
        ),
        ("sensor", "pads", "single", f"one of {list(PADS)}"),
        ("controller", "name", DEFAULT_CONTROLLER, f"one of {ctls}"),
    ]
    lines = ["| field | default | allowed |", "|---|---|---|"]
    lines += [f"| `[{s}] {f}` | {d or '-'} | {a} |" for s, f, d, a in rows]
    return lines


_OF = {"terrain": "kind", "controller": "controller"}


def near_miss(word: str, allowed) -> str:
    """ " (did you mean 'X'?)" for a mistyped top-level key: X a near key of
    `allowed` or a near field of a section as section.field (durration ->
    run.duration); else ""."""
    near = {n: n for n in allowed}
    for sec_name in SECTIONS:
        for f in section_fields(sec_name):
            near.setdefault(f, f"{sec_name}.{f}")
    hint = did_you_mean(word, list(near))
    return f" (did you mean {near[hint.split(chr(39))[1]]!r}?)" if hint else ""


def paths() -> list[str]:
    """Every field as section.field: what a sweep may set."""
    return [f"{s}.{f}" for s in SECTIONS for f in section_fields(s)]


def unit(path: str) -> str:
    """The SI unit of section.field as its declaration gives it ("1": a
    ratio, a count, a seed or a text)."""
    lim = field_limit(path)
    return (lim.unit if lim is not None else "") or "1"


def axis_label(path: str) -> str:
    """`path [unit]` for a plot axis (the bare path for a ratio or a text)."""
    u = unit(path)
    return path if u == "1" else f"{path} [{u}]"


def _names(cls: type) -> list[str]:
    return [f.name for f in dataclasses.fields(cls)]


# -- the loader ---------------------------------------------------------------


class _Names:
    """How an error names a field: its override's own label (a flag, a swept
    field with its point), else where it is in the file."""

    def __init__(
        self, where: str, table: str, labels: Mapping[str, str], override_dir: str
    ):
        self.where, self.table, self.labels = where, table, labels
        self.override_dir = override_dir

    def __call__(self, section: str, field: str | None = None) -> str:
        for key in (f"{section}.{field}", section) if field else (section,):
            if key in self.labels:
                return self.labels[key]
        if field is None:
            return f"{self.where}[{self.table}{section}]"
        return f"{self.where}[{self.table}{section}] {field}"

    def base_dir(self, section: str, field: str, base_dir: str) -> str:
        """Where a relative file named by this field is: override_dir for an
        override (the working directory for a flag), else base_dir."""
        overridden = f"{section}.{field}" in self.labels or section in self.labels
        return self.override_dir if overridden else base_dir


def merge(tables: Mapping, overrides: Mapping[str, Any]) -> dict:
    """tables with overrides applied: "section.field" sets one field (a
    section given as a string becomes its SHORTHAND table first); "section"
    or "name" replaces the whole entry."""
    out = copy.deepcopy(dict(tables))
    for path, value in overrides.items():
        if "." not in path:
            out[path] = value
            continue
        section, field = path.split(".", 1)
        t = out.get(section, {})
        if isinstance(t, str) and section in SHORTHAND:
            t = {SHORTHAND[section]: t}
        out[section] = {**(t if isinstance(t, dict) else {}), field: value}
    return out


def load(
    tables: Mapping | None = None,
    overrides: Mapping[str, Any] | None = None,
    *,
    labels: Mapping[str, str] | None = None,
    where: str = "",
    table: str = "",
    base_dir: str | Path = "",
    override_dir: str | Path = "",
    allow_name: bool = True,
) -> ScenarioConfig:
    """The ScenarioConfig of `tables` (a scenario file's, a sweep's base)
    with `overrides` ({"run.duration": 5.0, "terrain": "smooth-soft", ...})
    applied. Errors are ConfigErrors naming the field: as labels[path] for an
    overridden one, else as `where`[`table`section] field; relative files
    are looked up in base_dir, those that overrides name in override_dir
    (default: the working directory, as for a command-line option)."""
    overrides = dict(overrides or {})
    labels = {p: labels.get(p, p) if labels else p for p in overrides} | dict(
        labels or {}
    )
    name_of = _Names(where, table, labels, str(override_dir))
    d = merge(tables or {}, overrides)
    allowed = (*(("name",) if allow_name else ()), *SECTIONS)
    extra = sorted(set(d) - set(allowed))
    if extra:
        home = [s for s in SECTIONS if extra[0] in section_fields(s)]
        if home:
            hint = f" (it belongs in [{table}{home[0]}])"
        else:
            hint = near_miss(extra[0], allowed)
        raise ConfigError(
            f"{where}{f'[{table[:-1]}] ' if table else ''}unknown field "
            f"{extra[0]!r}{hint}; allowed: {', '.join(allowed)}"
        )
    sec = {s: _table(d.get(s, {}), s, name_of) for s in SECTIONS}
    base_dir = str(base_dir)

    terrain = _terrain(sec["terrain"], name_of, base_dir)
    sensor = _sensor(sec["sensor"], name_of, base_dir)
    controller = _controller(sec["controller"], name_of)
    adc = _adc(sec["adc"], name_of)
    imu = _dataclass(IMUConfig, sec["imu"], "imu", name_of)
    run = _run(sec["run"], name_of, adc.period)
    name = d.get("name")
    if name is not None:
        check_name(name, labels.get("name", f"{where}name"))
    layer = "-imu" if getattr(controller.params, "balance", "none") == "imu" else ""
    name = name or f"{terrain.label}-{controller.name}{layer}-s{run.seed}"
    return ScenarioConfig(
        name=name,
        terrain=terrain,
        sensor=sensor,
        controller=controller,
        adc=adc,
        imu=imu,
        run=run,
    )


def check_name(name: Any, src: str) -> None:
    if not isinstance(name, str) or not name or "/" in name or name.startswith("."):
        raise ConfigError(
            f"{src} = {name!r}: must be a non-empty file name (no '/', "
            "not starting with '.')"
        )


def _table(v: Any, section: str, name_of: _Names) -> dict:
    if isinstance(v, str) and section in SHORTHAND:
        return {SHORTHAND[section]: v}
    if not isinstance(v, dict):
        raise ConfigError(f"{name_of(section)} must be a table, got {v!r}")
    return dict(v)


def _unknown(d: Mapping, allowed, section: str, name_of: _Names) -> None:
    extra = sorted(set(d) - set(allowed))
    if extra:
        raise ConfigError(
            f"{name_of(section)} unknown field {extra[0]!r}"
            f"{did_you_mean(extra[0], allowed)}; allowed: "
            f"{', '.join(sorted(allowed))}"
        )


def _dataclass(cls: type, fields: dict, section: str, name_of: _Names):
    from khr3hv.fields import check_numbers

    _unknown(fields, _names(cls), section, name_of)
    try:
        check_numbers(cls, fields)
        return cls(**fields)
    except (ValueError, TypeError) as e:
        raise ConfigError(_named(str(e), section, fields, name_of)) from None


def _named(
    msg: str, section: str, fields: Mapping, name_of: _Names, other: str = "{} {}"
) -> str:
    """A section's error "field = ..." (or "Class.field = ...", as a
    terrain's own check names it) with the field named as name_of does; any
    other error formatted by `other` with the section's name."""
    field = re.match(r"(?:[A-Z]\w*\.)?(\w+) =", msg)
    if field and field.group(1) in fields:
        return name_of(section, field.group(1)) + msg[field.end(1) :]
    return other.format(name_of(section), msg)


def _terrain(t: dict, name_of: _Names, base_dir: str) -> TerrainConfig:
    from khr3hv import terrains

    t = dict(t)
    spec = t.get("preset", "smooth-hard" if "kind" not in t else None)
    where = name_of("terrain", "preset" if "preset" in t else None)
    if spec is not None:
        if not isinstance(spec, str):
            raise ConfigError(
                f"{where} = {spec!r}: must be a preset name or a .toml file, "
                f"one of {terrains.names()}"
            )
        if not spec.endswith(".toml") and spec not in terrains.PRESETS:
            raise ConfigError(
                f"{where} = {spec!r} is unknown"
                f"{did_you_mean(spec, terrains.names())}: must be a .toml file "
                f"or one of {terrains.names()}"
            )
        t["preset"] = spec
    rest = {k: v for k, v in t.items() if k != "preset"}
    if spec is None:
        label = str(t.get("kind"))
    elif spec.endswith(".toml"):
        label = Path(spec).stem + ("-custom" if rest else "")
    else:
        label = spec + ("-custom" if rest else "")
    src = name_of("terrain")
    try:
        ground = terrains.from_table(
            t, where=src, base_dir=name_of.base_dir("terrain", "preset", base_dir)
        )
    except (ValueError, TypeError, KeyError, OSError) as e:
        msg = str(e)
        if msg.startswith(src):  # a nested terrain file's error, named already
            raise ConfigError(msg) from None
        raise ConfigError(_named(msg, "terrain", t, name_of, "{}: {}")) from None
    return TerrainConfig(label=label, ground=ground)


def sensor_params(spec: Any, src: str, base_dir: str = ""):
    """SensorParams of a preset name or a sensor .toml file (khr3hv fit
    --out; relative to base_dir), or a ConfigError naming it as src."""
    from khr3hv import sensor

    if not isinstance(spec, str):
        raise ConfigError(
            f"{src} = {spec!r}: must be a preset name or a sensor .toml file, "
            f"one of {sorted(sensor.PRESETS)}"
        )
    from khr3hv.fields import preset_file

    path = preset_file(spec, base_dir)
    if path is not None:
        from khr3hv.hardware.fit import load_sensor_toml

        try:
            return load_sensor_toml(path)
        except OSError as e:
            raise ConfigError(f"{src} = {spec!r}: {e.strerror}") from None
        except ValueError as e:
            raise ConfigError(f"{src}: {e}") from None
    if spec not in sensor.PRESETS:
        raise ConfigError(
            f"{src} = {spec!r} is unknown{did_you_mean(spec, sensor.PRESETS)}"
            f": must be one of {sorted(sensor.PRESETS)} or a sensor .toml file"
        )
    return sensor.preset(spec)


def _sensor(s: dict, name_of: _Names, base_dir: str) -> SensorConfig:
    from khr3hv import sensor

    _unknown(s, section_fields("sensor"), "sensor", name_of)
    spec = s.pop("preset", sensor.DEFAULT_PRESET)
    pads = s.pop("pads", "single")
    params = sensor_params(
        spec,
        name_of("sensor", "preset"),
        name_of.base_dir("sensor", "preset", base_dir),
    )
    if pads not in PADS:
        raise ConfigError(
            f"{name_of('sensor', 'pads')} = {pads!r}{did_you_mean(pads, PADS)}: "
            "must be 'single' or 'quad'"
        )
    if s:
        from khr3hv.fields import check_numbers

        try:
            check_numbers(sensor.SensorParams, s)
            params = params.replace(**s)
        except (ValueError, TypeError) as e:
            raise ConfigError(_named(str(e), "sensor", s, name_of)) from None
    return SensorConfig(preset=spec, pads=pads, params=params)


def _controller(c: dict, name_of: _Names) -> ControllerConfig:
    from khr3hv import controllers

    name = c.pop("name", DEFAULT_CONTROLLER)
    if name not in controllers.names():
        p = controllers.broken(name)
        if p is not None:  # a plugin that could not be loaded
            raise ConfigError(
                f"{name_of('controller', 'name')} = {name!r}: {p.message()}"
            )
        raise ConfigError(
            f"{name_of('controller', 'name')} = {name!r} is unknown"
            f"{did_you_mean(name, controllers.names())}: must be one of "
            f"{controllers.names()}"
        )
    cls = controllers.config_class(name)
    if "v_ref" in c and "v_ref" not in _names(cls):
        raise ConfigError(
            f"{name_of('controller', 'v_ref')}: controller {name!r} has no v_ref "
            "threshold"
        )
    return ControllerConfig(name=name, params=_dataclass(cls, c, "controller", name_of))


def _adc(a: dict, name_of: _Names) -> ADCConfig:
    from khr3hv import terrains

    adc = _dataclass(ADCConfig, a, "adc", name_of)
    dt = terrains.DESIGN_TIMESTEP  # the model's physics step
    if abs(round(adc.period / dt) * dt - adc.period) > 1e-9:
        raise ConfigError(
            f"{name_of('adc', 'period')} = {adc.period!r}: must be a multiple of "
            f"the {dt:g} s physics timestep"
        )
    return adc


def _run(r: dict, name_of: _Names, period: float) -> RunConfig:
    _unknown(r, _names(RunConfig), "run", name_of)
    values = {
        k: limit(RunConfig, k).convert(v, name_of("run", k)) for k, v in r.items()
    }
    run = RunConfig(**values)
    check_ticks(run.duration, period, name_of("run", "duration"))
    return run
