"""Headless batch sweeps: a grid and/or random sample over scenario fields,
episodes run in mujoco.batch.Batch, results in resumable Parquet chunks.

    khr3hv sweep SPEC.toml --out DIR [--threads N] [--backend local|ray]
    khr3hv sweep-plot DIR

docs/sweep.md describes the spec, the outputs and the resume rules.
"""

from __future__ import annotations

import contextlib
import dataclasses
import fcntl
import hashlib
import itertools
import json
import math
import os
import socket
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from khr3hv.cli import did_you_mean

FORMAT = 1
MANIFEST = "sweep.json"
CHUNK_DIR = "chunks"
EPISODES_FILE = "episodes.parquet"
SUMMARY_FILES = ("summary.parquet", "summary.csv")
METRICS = (
    ("fell", "bool"),
    ("fall_time_s", "float64"),
    ("steps", "int64"),
    ("distance_m", "float64"),
    ("mean_step_s", "float64"),
    ("mean_transit_delay_s", "float64"),
    ("mean_land_speed_m_s", "float64"),
    ("peak_force_l_n", "float64"),
    ("peak_force_r_n", "float64"),
    ("diverged", "bool"),
    ("warned", "bool"),
)
TOP_KEYS = ("episodes_per_point", "seed", "chunk_size", "base", "grid", "random")
BASE_KEYS = (
    "duration",
    "pads",
    "vary_terrain_seed",
    "perturb_xy",
    "perturb_yaw",
    "terrain",
    "controller",
    "sensor",
    "adc",
)
# scalar episode fields a grid or random sample may set directly
EPISODE_FIELDS = ("duration", "pads", "vary_terrain_seed", "perturb_xy", "perturb_yaw")
SECTIONS = ("terrain", "controller", "sensor", "adc")
RANDOM_KEYS = ("min", "max", "log", "int", "choices")
# khr3hv.scenario.SECTIONS: what a scenario file has at the top level
SCENARIO_KEYS = ("name", "terrain", "sensor", "controller", "adc", "run")
MAX_EPISODES = 10_000_000
LOCK_FILE = ".sweep.lock"  # flock held by the running sweep; pid and host in it
DEFAULT_CHUNK = 32


class SpecError(ValueError):
    """A sweep spec that cannot run: the message names the field."""


# -- spec -------------------------------------------------------------------


@dataclass
class Episode:
    """One episode of the plan: its grid point, index within the point, seed
    and the resolved episode config (terrain as a Terrain object)."""

    point: int
    index: int
    seed: int
    config: Any  # episode.EpisodeConfig
    key: str  # configs with equal keys can share one Batch


@dataclass
class Plan:
    spec: dict  # canonical spec (what the hash covers)
    sha256: str
    params: list[str]  # swept dotted paths, in spec order
    points: list[dict]  # point id -> {path: value}
    episodes: list[Episode]  # in execution order
    chunk_size: int
    durations: list[float]  # per point [s]

    @property
    def nchunks(self) -> int:
        return math.ceil(len(self.episodes) / self.chunk_size)

    def chunk(self, i: int) -> list[Episode]:
        return self.episodes[i * self.chunk_size : (i + 1) * self.chunk_size]


def load_spec(path: str | Path) -> Plan:
    """Parse, validate and expand a spec file."""
    from khr3hv.fields import read_toml

    path = Path(path)
    raw = read_toml(path, "spec file", "a sweep spec", SpecError)
    return plan(raw, base_dir=path.parent)


def _flatten(d: dict, prefix: str, leaf: Callable[[Any], bool]) -> list[tuple]:
    out = []
    for k, v in d.items():
        p = f"{prefix}{k}"
        if isinstance(v, dict) and not leaf(v):
            out += _flatten(v, p + ".", leaf)
        else:
            out.append((p, v))
    return out


def _is_range(v: dict) -> bool:
    return bool(v) and set(v) <= set(RANDOM_KEYS)


def _number(x) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool)


def _check_int(name: str, v, lo: int, hi: int) -> int:
    if not isinstance(v, int) or isinstance(v, bool) or not lo <= v <= hi:
        raise SpecError(
            f"{name} = {v!r} is out of range: must be an integer in [{lo}, {hi}]"
        )
    return v


def _allowed_paths() -> list[str]:
    from khr3hv import controllers, sensor, terrains

    fields = set()
    for make in terrains.PRESETS.values():
        fields |= {f.name for f in dataclasses.fields(make())}
    ctl = set()
    for n in controllers.names():
        ctl |= {f.name for f in dataclasses.fields(controllers.config_class(n))}
    sen = {f.name for f in dataclasses.fields(sensor.SensorParams)}
    from khr3hv.mcu import ADCConfig

    adc = {f.name for f in dataclasses.fields(ADCConfig)}
    return (
        ["seed", *EPISODE_FIELDS]
        + [f"terrain.{x}" for x in ["preset", *sorted(fields)]]
        + [f"controller.{x}" for x in ["name", *sorted(ctl)]]
        + [f"sensor.{x}" for x in ["preset", *sorted(sen)]]
        + [f"adc.{x}" for x in sorted(adc)]
    )


def _check_path(where: str, path: str) -> None:
    allowed = _allowed_paths()
    if path not in allowed:
        raise SpecError(
            f"{where} field {path!r} is unknown{did_you_mean(path, allowed)}; "
            f"allowed: {', '.join(allowed)}"
        )


def _canonical_base(base: dict, base_dir: Path) -> dict:
    if not isinstance(base, dict):
        raise SpecError("base must be a table")
    unknown = sorted(set(base) - set(BASE_KEYS))
    if unknown:
        raise SpecError(
            f"base field(s) {unknown} unknown{did_you_mean(unknown[0], BASE_KEYS)}; "
            f"allowed: {list(BASE_KEYS)}"
        )
    out = {k: v for k, v in base.items() if k not in SECTIONS}
    for s in SECTIONS:
        v = base.get(s, {})
        if isinstance(v, str) and s in ("terrain", "sensor"):
            v = {"preset": v}
        elif isinstance(v, str) and s == "controller":
            v = {"name": v}
        if not isinstance(v, dict):
            raise SpecError(f"base.{s} must be a table (or a name), got {v!r}")
        out[s] = dict(v)
    t = out["terrain"]
    if "preset" in t and "file" in t:
        raise SpecError("base.terrain: give 'preset' or 'file', not both")
    if "file" in t:
        f = Path(t["file"])
        f = f if f.is_absolute() else base_dir / f
        if not f.is_file():
            raise SpecError(f"base.terrain.file = {t['file']!r}: no such file")
        # the hash covers the file's content, not where it lies
        t["file_sha256"] = hashlib.sha256(f.read_bytes()).hexdigest()
        t["_path"] = str(f)
    return out


def plan(raw: dict, *, base_dir: str | Path = ".") -> Plan:
    """Validate a parsed spec and expand it into points and episodes."""
    base_dir = Path(base_dir)
    unknown = sorted(set(raw) - set(TOP_KEYS))
    if unknown:
        if set(unknown) <= set(SCENARIO_KEYS) and not set(raw) & set(TOP_KEYS):
            raise SpecError(
                f"a scenario file, not a sweep spec (it has {unknown[0]!r}, no "
                "grid or random): run it with `khr3hv run FILE`"
            )
        raise SpecError(
            f"unknown top-level field(s) {unknown}"
            f"{did_you_mean(unknown[0], TOP_KEYS)}; allowed: {list(TOP_KEYS)}"
        )
    per = _check_int("episodes_per_point", raw.get("episodes_per_point", 1), 1, 100_000)
    seed = _check_int("seed", raw.get("seed", 0), 0, 2**31 - 1)
    chunk = _check_int("chunk_size", raw.get("chunk_size", DEFAULT_CHUNK), 1, 4096)
    base = _canonical_base(raw.get("base", {}), base_dir)

    grid_raw = raw.get("grid", {})
    if not isinstance(grid_raw, dict):
        raise SpecError("grid must be a table of field = [values]")
    grid = []
    for p, vals in _flatten(grid_raw, "", lambda v: False):
        _check_path("grid", p)
        if not isinstance(vals, list) or not vals:
            raise SpecError(f"grid field {p!r} = {vals!r}: must be a non-empty list")
        grid.append([p, vals])

    rnd_raw = raw.get("random", {})
    if not isinstance(rnd_raw, dict):
        raise SpecError("random must be a table")
    rnd_raw = dict(rnd_raw)
    n_random = _check_int("random.n", rnd_raw.pop("n", 0), 0, 1_000_000)
    rseed = _check_int("random.seed", rnd_raw.pop("seed", seed), 0, 2**31 - 1)
    ranges = []
    for p, r in _flatten(rnd_raw, "", _is_range):
        _check_path("random", p)
        ranges.append([p, _check_range(p, r)])
    if ranges and n_random < 1:
        raise SpecError(
            "random.n is missing or 0: must be an integer >= 1 when "
            "random ranges are given"
        )
    if n_random and not ranges:
        raise SpecError("random.n is set but no random ranges are given")
    paths = [p for p, _ in grid] + [p for p, _ in ranges]
    dup = sorted({p for p in paths if paths.count(p) > 1})
    if dup:
        raise SpecError(f"field(s) {dup} appear in both grid and random")

    canonical = {
        "format": FORMAT,
        "episodes_per_point": per,
        "seed": seed,
        "chunk_size": chunk,
        "base": {k: v for k, v in base.items()},
        "grid": grid,
        "random": {"n": n_random, "seed": rseed, "ranges": ranges},
    }
    canonical["base"]["terrain"] = {
        k: v for k, v in base["terrain"].items() if k != "_path"
    }
    text = json.dumps(canonical, sort_keys=True, separators=(",", ":"))
    sha = hashlib.sha256(text.encode()).hexdigest()

    # sized from the axis lengths first: the product itself can outgrow memory
    npoints = math.prod(len(v) for _, v in grid) * (n_random if ranges else 1)
    if npoints * per > MAX_EPISODES:
        raise SpecError(
            f"{npoints} points ({' x '.join(str(len(v)) for _, v in grid) or '1'}"
            f" grid{f' x random.n = {n_random}' if ranges else ''}) x "
            f"episodes_per_point = {per} is {npoints * per} episodes: must be "
            f"<= {MAX_EPISODES}"
        )
    # points: grid product (spec order, last field fastest) x random draws
    combos = [
        dict(zip([p for p, _ in grid], c, strict=True))
        for c in itertools.product(*[v for _, v in grid])
    ]
    if ranges:
        rng = np.random.default_rng(rseed)
        draws = [{p: _draw(rng, r) for p, r in ranges} for _ in range(n_random)]
        combos = [{**g, **d} for g in combos for d in draws]
    params = paths
    episodes: list[Episode] = []
    durations = []
    for i, c in enumerate(combos):
        cfg = _episode_config(base, c)
        durations.append(cfg.duration)
        s0 = int(c.get("seed", seed))
        key = _batch_key(cfg)
        episodes += [Episode(i, j, s0 + j, cfg, key) for j in range(per)]
    # configs that can share a Batch run next to each other
    order = {k: n for n, k in enumerate(dict.fromkeys(e.key for e in episodes))}
    episodes.sort(key=lambda e: (order[e.key], e.point, e.index))
    return Plan(canonical, sha, params, combos, episodes, chunk, durations)


def _check_range(p: str, r) -> dict:
    if not isinstance(r, dict) or not _is_range(r):
        raise SpecError(
            f"random field {p!r} = {r!r}: must be a table with min and "
            f"max (optional log, int) or choices = [...]"
        )
    if "choices" in r:
        if (
            set(r) != {"choices"}
            or not isinstance(r["choices"], list)
            or not r["choices"]
        ):
            raise SpecError(
                f"random field {p!r}: choices must be a non-empty list and stand alone"
            )
        return dict(r)
    lo, hi = r.get("min"), r.get("max")
    if not (
        _number(lo)
        and _number(hi)
        and math.isfinite(lo)
        and math.isfinite(hi)
        and lo <= hi
    ):
        raise SpecError(
            f"random field {p!r}: min = {lo!r}, max = {hi!r}: must be "
            "finite numbers with min <= max"
        )
    for flag in ("log", "int"):
        if not isinstance(r.get(flag, False), bool):
            raise SpecError(
                f"random field {p!r}: {flag} = {r[flag]!r} must be true or false"
            )
    if r.get("log") and lo <= 0:
        raise SpecError(f"random field {p!r}: log = true needs min > 0, got {lo!r}")
    if r.get("int") and not (isinstance(lo, int) and isinstance(hi, int)):
        raise SpecError(f"random field {p!r}: int = true needs integer min and max")
    return dict(r)


def _draw(rng: np.random.Generator, r: dict):
    if "choices" in r:
        return r["choices"][int(rng.integers(len(r["choices"])))]
    lo, hi = r["min"], r["max"]
    if r.get("int"):
        return int(rng.integers(lo, hi + 1))
    if r.get("log"):
        return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))
    return float(rng.uniform(lo, hi))


def _episode_config(base: dict, point: dict):
    """The EpisodeConfig of a point; errors name the offending field."""
    from khr3hv import controllers, episode, terrains
    from khr3hv.mcu import ADCConfig
    from khr3hv.sensor import DEFAULT_PRESET, PRESETS, SensorParams, preset

    sec = {s: dict(base[s]) for s in SECTIONS}
    top = {k: base[k] for k in EPISODE_FIELDS if k in base}
    for p, v in point.items():
        if p == "seed":
            _check_int("seed", v, 0, 2**31 - 1)
            continue
        if "." in p:
            s, f = p.split(".", 1)
            sec[s][f] = v
            if p == "terrain.preset":
                for k in ("file", "_path", "file_sha256"):
                    sec[s].pop(k, None)
        else:
            top[p] = v
    where = _where(point)

    t = sec["terrain"]
    path = t.pop("_path", None)
    t.pop("file", None)
    t.pop("file_sha256", None)
    try:
        if path is not None:
            ground = terrains.load_toml(path)
        else:
            name = t.pop("preset", "smooth-hard")
            if not isinstance(name, str) or name not in terrains.PRESETS:
                raise SpecError(
                    f"terrain.preset{where} = {name!r} is unknown"
                    f"{did_you_mean(name, terrains.names())}; allowed: "
                    f"{terrains.names()}"
                )
            ground = terrains.preset(name)
        if "friction" in t and _number(t["friction"]):
            t["friction"] = (float(t["friction"]), *ground.friction[1:])
        if t:
            fields = {**ground.metadata(), **t}
            fields.pop("effective_plate_mass", None)
            ground = terrains.from_dict(fields, where=f"terrain{where}")
    except SpecError:
        raise
    except (ValueError, TypeError) as e:
        raise SpecError(f"terrain{where}: {e}") from None

    c = sec["controller"]
    name = c.pop("name", "table2")
    if name not in controllers.names():
        raise SpecError(
            f"controller.name{where} = {name!r}"
            f"{did_you_mean(name, controllers.names())}: allowed: {controllers.names()}"
        )
    allowed = [f.name for f in dataclasses.fields(controllers.config_class(name))]
    unknown = sorted(set(c) - set(allowed))
    if unknown:
        raise SpecError(
            f"controller{where}: unknown field(s) {unknown} for "
            f"{name!r}{did_you_mean(unknown[0], allowed)}; allowed: {allowed}"
        )
    try:
        ctl = controllers.make_config(name, c)
    except (ValueError, TypeError) as e:
        raise SpecError(f"controller{where}: {e}") from None

    s = sec["sensor"]
    sname = s.get("preset", DEFAULT_PRESET)
    if not isinstance(sname, str) or sname not in PRESETS:
        raise SpecError(
            f"sensor.preset{where} = {sname!r} is unknown"
            f"{did_you_mean(sname, PRESETS)}; allowed: {sorted(PRESETS)}"
        )
    try:
        sp = preset(s.pop("preset", DEFAULT_PRESET))
        sp = sp.replace(**s) if s else sp
    except (ValueError, TypeError) as e:
        raise SpecError(f"sensor{where}: {e}") from None
    assert isinstance(sp, SensorParams)

    try:
        adc = ADCConfig(**sec["adc"])
    except TypeError:
        allowed = [f.name for f in dataclasses.fields(ADCConfig)]
        bad = sorted(set(sec["adc"]) - set(allowed))
        hint = did_you_mean(bad[0], allowed) if bad else ""
        raise SpecError(
            f"adc{where}: unknown field in {sorted(sec['adc'])}{hint}; "
            f"allowed: {allowed}"
        ) from None
    except ValueError as e:
        raise SpecError(f"adc{where}: {e}") from None

    from khr3hv.scenario import DEFAULTS, check_ticks

    dur = top.get("duration", DEFAULTS["duration"])
    if not (_number(dur) and 0 < dur <= 3600):
        raise SpecError(
            f"duration{where} = {dur!r} is out of range: must be in (0, 3600] s"
        )
    try:  # episode.run refuses it, so refuse it here, before any chunk runs
        check_ticks(float(dur), adc.period)
    except ValueError as e:
        raise SpecError(f"{e}{where}") from None
    pads = top.get("pads", "single")
    if pads not in ("single", "quad"):
        raise SpecError(
            f"pads{where} = {pads!r}{did_you_mean(pads, ('single', 'quad'))}: "
            "allowed: ['single', 'quad']"
        )
    vary = top.get("vary_terrain_seed", True)
    if not isinstance(vary, bool):
        raise SpecError(f"vary_terrain_seed{where} = {vary!r}: must be true or false")
    pert = {}
    for k, hi in (("perturb_xy", 0.05), ("perturb_yaw", math.pi)):
        v = top.get(k, getattr(episode.EpisodeConfig, k))
        if not (_number(v) and 0 <= v <= hi):
            raise SpecError(
                f"{k}{where} = {v!r} is out of range: must be in [0, {hi:g}]"
            )
        pert[k] = float(v)
    return episode.EpisodeConfig(
        terrain=ground,
        controller=name,
        controller_config=ctl,
        adc=adc,
        duration=float(dur),
        sensor=sp,
        pads=pads,
        vary_terrain_seed=vary,
        **pert,
    )


def _where(point: dict) -> str:
    return f" (point {point})" if point else ""


def _batch_key(cfg) -> str:
    """Configs with equal keys share one Batch: everything but the terrain's
    values must match, and the terrains must compile to models of equal size."""
    t = cfg.terrain
    shape = (
        t.kind,
        t.compliant,
        tuple(t.extent),
        getattr(t, "cell_size", None),
        getattr(t, "count", None),
        str(getattr(t, "path", "")),
    )
    rest = dataclasses.replace(cfg, terrain=None)
    return repr((shape, rest))


# -- execution --------------------------------------------------------------


def run_chunk(
    episodes: Sequence[Episode], threads: int = 1, *, on_tick=None
) -> dict[str, list]:
    """Run a chunk's episodes, one Batch per batch key: columns of rows in
    the chunk's order. on_tick goes to every episode.run (tests)."""
    from khr3hv import episode

    cols: dict[str, list] = {"point_id": [], "episode": [], "seed": []}
    cols.update({m: [] for m, _ in METRICS})
    groups: dict[str, list[Episode]] = {}
    for e in episodes:
        groups.setdefault(e.key, []).append(e)
    results: dict[int, dict] = {}
    for group in groups.values():
        cfg = dataclasses.replace(
            group[0].config, terrain=[e.config.terrain for e in group]
        )
        seeds = [e.seed for e in group]
        try:
            r = episode.run(cfg, seeds, nthread=threads, on_tick=on_tick)
            rows = r.per_episode()
        except ValueError:
            if len(group) == 1:
                raise
            # models that could not share a Batch after all: one at a time
            rows = []
            for e in group:
                one = dataclasses.replace(e.config, terrain=[e.config.terrain])
                rows += episode.run(
                    one, [e.seed], nthread=threads, on_tick=on_tick
                ).per_episode()
        for e, row in zip(group, rows, strict=True):
            results[id(e)] = row
    for e in episodes:
        row = results[id(e)]
        cols["point_id"].append(e.point)
        cols["episode"].append(e.index)
        cols["seed"].append(e.seed)
        for m, _ in METRICS:
            cols[m].append(row[m])
    return cols


def _param_type(values: list) -> str:
    if all(isinstance(v, bool) for v in values):
        return "bool"
    if all(isinstance(v, int) and not isinstance(v, bool) for v in values):
        return "int64"
    if all(_number(v) for v in values):
        return "float64"
    if all(isinstance(v, str) for v in values):
        return "string"
    return "json"


def _param_value(v, kind: str):
    if kind == "float64":
        return float(v)
    if kind == "json":
        return json.dumps(v)
    return v


def episode_schema(p: Plan):
    import pyarrow as pa

    fields = [("point_id", pa.int64()), ("episode", pa.int64()), ("seed", pa.int64())]
    fields += [(n, _pa(_param_type([pt[n] for pt in p.points]))) for n in p.params]
    fields += [(m, _pa(t)) for m, t in METRICS]
    return pa.schema(fields)


def _pa(kind: str):
    import pyarrow as pa

    return {
        "bool": pa.bool_(),
        "int64": pa.int64(),
        "float64": pa.float64(),
        "string": pa.string(),
        "json": pa.string(),
    }[kind]


def _chunk_table(p: Plan, cols: dict[str, list]):
    import pyarrow as pa

    schema = episode_schema(p)
    data = dict(cols)
    for n in p.params:
        kind = _param_type([pt[n] for pt in p.points])
        data[n] = [_param_value(p.points[i][n], kind) for i in cols["point_id"]]
    return pa.table({f.name: data[f.name] for f in schema}, schema=schema)


def _fsync_dir(d: Path) -> None:
    try:
        fd = os.open(d, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def atomic_write(path: Path, write: Callable[[Any], None]) -> None:
    """write(file) into a temp file beside path, fsync, os.replace: readers
    see the old file or the whole new one, never a part."""
    tmp = path.parent / f".{path.name}.{os.getpid()}.tmp"
    try:
        with open(tmp, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    _fsync_dir(path.parent)


def _write_parquet(path: Path, table) -> None:
    import pyarrow.parquet as pq

    atomic_write(path, lambda f: pq.write_table(table, f))


def chunk_path(out: Path, i: int) -> Path:
    return out / CHUNK_DIR / f"chunk-{i:06d}.parquet"


def check_out(out: Path) -> None:
    """Refuse an --out that cannot be a sweep directory: a NUL byte in it, a
    file, under a file, or in a directory we may not write into."""
    s = str(out)
    if "\0" in s:
        raise SpecError(f"--out {s!r}: a path must not contain a NUL byte")
    try:
        if out.exists() and not out.is_dir():
            raise SpecError(f"--out {s!r} is a file, not a directory")
        parent = out
        while not parent.exists() and parent != parent.parent:
            parent = parent.parent
        if not parent.is_dir():
            raise SpecError(f"--out {s!r}: {str(parent)!r} is a file, not a directory")
        if not os.access(parent, os.W_OK | os.X_OK):
            raise SpecError(f"--out {s!r}: {str(parent)!r} is not writable")
    except OSError as e:
        raise SpecError(f"--out {s!r}: {e.strerror}") from None


def prepare_dir(out: Path, p: Plan, spec_text: str) -> None:
    """Create DIR for this spec, or accept it if it holds the same spec;
    refuse a DIR with another spec or with files that are not a sweep's."""
    check_out(out)
    man = out / MANIFEST
    if man.exists():
        try:
            old = json.loads(man.read_text())
        except (OSError, ValueError) as e:
            raise SpecError(f"{man} is unreadable ({e}); use a new --out") from None
        if old.get("spec_sha256") != p.sha256:
            raise SpecError(
                f"--out {str(out)!r} holds a sweep of a different spec "
                f"(hash {str(old.get('spec_sha256'))[:12]}, this spec "
                f"{p.sha256[:12]}); rerun with the original spec to resume, or "
                "choose a new --out"
            )
        return
    _refuse_foreign(out)
    (out / CHUNK_DIR).mkdir(parents=True, exist_ok=True)
    atomic_write(out / "spec.toml", lambda f: f.write(spec_text.encode()))
    manifest = {
        "format": FORMAT,
        "spec_sha256": p.sha256,
        "episodes": len(p.episodes),
        "points": len(p.points),
        "chunk_size": p.chunk_size,
        "chunks": p.nchunks,
        "params": p.params,
        "spec": p.spec,
    }
    # the manifest goes last: its presence marks the directory as ours
    atomic_write(man, lambda f: f.write(json.dumps(manifest, indent=1).encode()))


def _foreign(out: Path) -> bool:
    """out holds something and no manifest: not (yet) a sweep directory. Our
    lock file, our temp files and an empty chunks/ (a sweep killed while
    creating the directory) do not count."""
    if not out.is_dir() or (out / MANIFEST).exists():
        return False
    for e in out.iterdir():
        if e.is_symlink() or not (e.is_file() or e.is_dir()):
            return True
        if e.name == LOCK_FILE or (e.name.endswith(".tmp") and _our_tmp(e.name)):
            continue
        if e.name == CHUNK_DIR and e.is_dir() and not any(e.iterdir()):
            continue
        return True
    return False


def _refuse_foreign(out: Path) -> None:
    if _foreign(out):
        raise SpecError(
            f"--out {str(out)!r} exists and is not a sweep directory (no "
            f"{MANIFEST}); refusing to write into it: choose a new or empty --out"
        )


@contextlib.contextmanager
def locked(out: Path):
    """Hold out/LOCK_FILE (flock) while the block runs: a second sweep on the
    same directory is refused, naming the holder's pid. The kernel drops the
    lock when its process dies, SIGKILL included, so a lock never goes stale."""
    check_out(out)
    lock = out / LOCK_FILE
    if not lock.is_file():
        _refuse_foreign(out)  # before a lock file is written into it
        out.mkdir(parents=True, exist_ok=True)
    fd = os.open(lock, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW, 0o666)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            who = os.pread(fd, 200, 0).decode(errors="replace").split()
            pid = f"pid {who[0]}" if who else "pid unknown"
            if len(who) > 1 and who[1] != socket.gethostname():
                pid += f" on {who[1]}"
            raise SpecError(
                f"--out {str(out)!r} is busy: another sweep ({pid}) is running "
                "in it; wait for it to end, or choose another --out"
            ) from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()} {socket.gethostname()}\n".encode(), 0)
        _refuse_foreign(out)  # again, now that no sweep can be changing it
        yield
    finally:
        os.close(fd)


def _our_tmp(name: str) -> bool:
    """An atomic_write temp name of a file prepare_dir writes."""
    return any(
        name.startswith(f".{n}.") and name[len(n) + 2 : -4].isdigit()
        for n in ("spec.toml", MANIFEST)
    )


def remove_stale_tmp(out: Path) -> None:
    """Remove the temp files of killed sweeps (atomic_write's, never renamed,
    so incomplete). Only the lock holder calls it: no other sweep is writing."""
    names = ("spec.toml", MANIFEST, EPISODES_FILE, *SUMMARY_FILES)
    stale = [f for n in names for f in out.glob(f".{n}.*.tmp")]
    stale += (out / CHUNK_DIR).glob(".chunk-*.tmp")
    for tmp in stale:
        tmp.unlink(missing_ok=True)


def pending_chunks(out: Path, p: Plan) -> list[int]:
    remove_stale_tmp(out)
    return [i for i in range(p.nchunks) if not chunk_path(out, i).exists()]


class Progress:
    """Episodes done / total, episodes/s of this run and time left, on
    stderr: one line redrawn with \\r on a TTY, a line per update otherwise."""

    def __init__(self, total: int, done: int = 0, stream=None, every: float = 5.0):
        self.total, self.done, self.start_done = total, done, done
        self.stream = stream or sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.t0 = time.monotonic()
        self.every, self.last = every, -math.inf

    def line(self) -> str:
        dt = time.monotonic() - self.t0
        n = self.done - self.start_done
        rate = n / dt if dt > 0 and n else 0.0
        left = (self.total - self.done) / rate if rate else math.nan
        frac = self.done / self.total if self.total else 1.0
        if self.done >= self.total:
            left = 0.0
        width = 24
        bar = "#" * round(frac * width)
        eta = "?" if math.isnan(left) else _hms(left)
        return (
            f"sweep [{bar:<{width}}] {int(frac * 100):3d}%  {self.done}/{self.total} "
            f"episodes {rate:.2f} ep/s, {eta} left"
        )

    def update(self, n: int, force: bool = False) -> None:
        self.done += n
        now = time.monotonic()
        if self.tty:
            self.stream.write("\r" + self.line())
        elif force or self.done == self.total or now - self.last >= self.every:
            self.stream.write(self.line() + "\n")
            self.last = now
        self.stream.flush()

    def close(self) -> None:
        if self.tty:
            self.stream.write("\n")
            self.stream.flush()


def _hms(s: float) -> str:
    from khr3hv.scenario import hms

    return hms(s)


def run_sweep(
    p: Plan,
    out: str | Path,
    *,
    spec_text: str = "",
    threads: int = 0,
    backend: str = "local",
    address: str | None = None,
    progress: bool = True,
    on_tick=None,
) -> dict:
    """Run (or finish) the sweep into out; returns {"episodes": table,
    "summary": table, "ran": episodes run now (0: all were done before)}."""
    out = Path(out)
    # ray: many one-thread tasks fill a cluster; local: one Batch, all cores
    threads = threads or (1 if backend == "ray" else os.cpu_count() or 1)
    with locked(out):
        return _run_locked(
            p, out, spec_text, threads, backend, address, progress, on_tick
        )


def _run_locked(p, out, spec_text, threads, backend, address, progress, on_tick):
    from khr3hv.scenario import Interrupts

    prepare_dir(out, p, spec_text or json.dumps(p.spec))
    todo = pending_chunks(out, p)
    done = len(p.episodes) - sum(len(p.chunk(i)) for i in todo)
    bar = Progress(
        len(p.episodes), done, stream=sys.stderr if progress else open(os.devnull, "w")
    )
    if todo:
        bar.update(0, force=True)

    def save(i: int, cols: dict) -> None:
        _write_parquet(chunk_path(out, i), _chunk_table(p, cols))
        bar.update(len(cols["point_id"]))
        Interrupts.check_current()  # a signal a library swallowed stops here

    try:
        if backend == "local":
            for i in todo:
                Interrupts.check_current()
                save(i, run_chunk(p.chunk(i), threads, on_tick=on_tick))
        elif backend == "ray":
            _run_ray(p, todo, threads, address, save)
        else:
            raise SpecError(f"backend = {backend!r}: allowed: ['local', 'ray']")
    finally:
        bar.close()
    Interrupts.check_current()
    return {**finish(out, p), "ran": len(p.episodes) - done}


def _ray_chunk(episodes, threads):
    return run_chunk(episodes, threads)


def _run_ray(p: Plan, todo: list[int], threads: int, address, save) -> None:
    import ray

    started = not ray.is_initialized()
    if started:
        kw = {} if address else {"_node_ip_address": "127.0.0.1"}  # loopback only
        ray.init(address=address, include_dashboard=False, log_to_driver=False, **kw)
        from khr3hv.scenario import Interrupts

        Interrupts.reinstall_current()  # ray.init sets its own SIGTERM handler
    try:
        total = int(ray.cluster_resources().get("CPU", 1))
        per = max(1, min(threads, total))
        task = ray.remote(_ray_chunk).options(num_cpus=per, max_retries=2)
        refs = {task.remote(p.chunk(i), per): i for i in todo}
        while refs:
            ready, _ = ray.wait(list(refs), num_returns=1)
            for r in ready:
                save(refs.pop(r), ray.get(r))
    finally:
        if started:
            ray.shutdown()


def finish(out: Path, p: Plan) -> dict:
    """Combine the chunks into episodes.parquet and the per-point summary."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    tables = []
    for i in range(p.nchunks):
        t = pq.read_table(chunk_path(out, i))
        want = [(e.point, e.index) for e in p.chunk(i)]
        got = list(
            zip(t["point_id"].to_pylist(), t["episode"].to_pylist(), strict=True)
        )
        if got != want:
            raise SpecError(
                f"{chunk_path(out, i)} does not hold the episodes this "
                "spec expects; the directory was changed by hand"
            )
        tables.append(t)
    table = pa.concat_tables(tables).sort_by(
        [("point_id", "ascending"), ("episode", "ascending")]
    )
    _write_parquet(out / EPISODES_FILE, table)
    summary = summarize(p, table)
    _write_parquet(out / SUMMARY_FILES[0], summary)

    def csv(f):
        import pyarrow.csv as pcsv

        pcsv.write_csv(summary, f)

    atomic_write(out / SUMMARY_FILES[1], csv)
    return {"episodes": table, "summary": summary}


def summarize(p: Plan, table):
    """One row per point: success rate (neither fell nor diverged), counts,
    and mean and std of distance, speed, step duration and transit delay
    (NaNs of episodes without steps left out)."""
    import pyarrow as pa

    d = table.to_pydict()
    pid = np.asarray(d["point_id"])
    rows: dict[str, list] = {"point_id": list(range(len(p.points)))}
    for n in p.params:
        kind = _param_type([pt[n] for pt in p.points])
        rows[n] = [_param_value(pt[n], kind) for pt in p.points]
    cols = {k: [] for k in _SUMMARY_STATS}
    for i in range(len(p.points)):
        sel = pid == i
        fell = np.asarray(d["fell"])[sel]
        div = np.asarray(d["diverged"])[sel]
        dist = np.asarray(d["distance_m"], float)[sel]
        cols["episodes"].append(int(sel.sum()))
        cols["success_rate"].append(float(np.mean(~fell & ~div)))
        cols["falls"].append(int(fell.sum()))
        cols["diverged"].append(int(div.sum()))
        cols["warned"].append(int(np.asarray(d["warned"])[sel].sum()))
        speed = dist / p.durations[i]
        for name, a in (
            ("distance", dist),
            ("speed", speed),
            ("step", np.asarray(d["mean_step_s"], float)[sel]),
            ("transit_delay", np.asarray(d["mean_transit_delay_s"], float)[sel]),
            ("land_speed", np.asarray(d["mean_land_speed_m_s"], float)[sel]),
        ):
            unit = {"distance": "m", "speed": "mps", "land_speed": "mps"}.get(name, "s")
            m, s = _mean_std(a)
            cols[f"{name}_mean_{unit}"].append(m)
            cols[f"{name}_std_{unit}"].append(s)
    rows.update(cols)
    return pa.table(rows)


def _mean_std(a: np.ndarray) -> tuple[float, float]:
    a = a[np.isfinite(a)]
    if not len(a):
        return math.nan, math.nan
    return float(a.mean()), float(a.std(ddof=1)) if len(a) > 1 else 0.0


def format_summary(summary, max_rows: int = 200) -> str:
    d = summary.to_pydict()
    params = [c for c in d if c not in _SUMMARY_FIXED]

    def pm(a, b, fmt):
        return "nan" if a is None or math.isnan(a) else f"{a:{fmt}}±{b:{fmt}}"

    head = [
        "point",
        *params,
        "n",
        "success",
        "distance_m",
        "speed_mps",
        "step_s",
        "delay_s",
        "div",
        "warn",
    ]
    lines = []
    for i in range(min(len(d["point_id"]), max_rows)):
        lines.append(
            [
                str(d["point_id"][i]),
                *[_fmt(d[c][i]) for c in params],
                str(d["episodes"][i]),
                f"{d['success_rate'][i]:.2f}",
                pm(d["distance_mean_m"][i], d["distance_std_m"][i], ".3f"),
                pm(d["speed_mean_mps"][i], d["speed_std_mps"][i], ".4f"),
                pm(d["step_mean_s"][i], d["step_std_s"][i], ".3f"),
                pm(d["transit_delay_mean_s"][i], d["transit_delay_std_s"][i], ".3f"),
                str(d["diverged"][i]),
                str(d["warned"][i]),
            ]
        )
    w = [max(len(r[j]) for r in [head, *lines]) for j in range(len(head))]
    text = "\n".join(
        "  ".join(c.rjust(w[j]) for j, c in enumerate(r)) for r in [head, *lines]
    )
    if len(d["point_id"]) > max_rows:
        text += f"\n... {len(d['point_id']) - max_rows} more points in summary.csv"
    return text


# per-point summary columns besides the swept parameters
_SUMMARY_STATS = (
    "episodes",
    "success_rate",
    "falls",
    "diverged",
    "warned",
    "distance_mean_m",
    "distance_std_m",
    "speed_mean_mps",
    "speed_std_mps",
    "step_mean_s",
    "step_std_s",
    "transit_delay_mean_s",
    "transit_delay_std_s",
    "land_speed_mean_mps",
    "land_speed_std_mps",
)
_SUMMARY_FIXED = {"point_id", *_SUMMARY_STATS}


def _fmt(v) -> str:
    return f"{v:.4g}" if isinstance(v, float) else str(v)


# -- CLI --------------------------------------------------------------------
