"""A sweep's plan: a spec (TOML) validated and expanded into grid points
and episodes. The spec's base is a scenario (khr3hv.config), and the swept
fields are that scenario's section.field paths, so a sweep accepts exactly
what a scenario file does and checks it with the same loader."""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import itertools
import json
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from khr3hv import config
from khr3hv.fields import did_you_mean, number

FORMAT = 3
TOP_KEYS = ("episodes_per_point", "chunk_size", "base", "grid", "random")
RANDOM_KEYS = ("min", "max", "log", "int", "choices")
MAX_EPISODES = 10_000_000
# every point is resolved and checked before anything runs (about 60 us and
# 2 kB each): this many take seconds; a 1,000 x 1,000 grid took a minute
# and 3,000 x 3,000 2.4 GB, so larger grids are refused from their lengths
MAX_POINTS = 100_000
DEFAULT_CHUNK = 32


class SpecError(ValueError):
    """A sweep spec that cannot run: the message names the field."""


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


def _check_int(name: str, v, lo: int, hi: int) -> int:
    if not isinstance(v, int) or isinstance(v, bool) or not lo <= v <= hi:
        raise SpecError(
            f"{name} = {v!r} is out of range: must be an integer in [{lo}, {hi}]"
        )
    return v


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
        number(lo)
        and number(hi)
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


def _check_path(where: str, path: str, allowed: list[str]) -> None:
    field, _, key = path.rpartition(".")
    if path not in allowed and field in allowed:
        # `{ mn = 0.6 }`: a range table with a mistyped key
        raise SpecError(
            f"{where} field {field!r}: unknown key {key!r}"
            f"{did_you_mean(key, RANDOM_KEYS)}; a range table takes "
            f"{', '.join(RANDOM_KEYS)}"
        )
    if path not in allowed:
        raise SpecError(
            f"{where} field {path!r} is unknown{did_you_mean(path, allowed)}; "
            f"allowed: {', '.join(allowed)}"
        )


def _scenario(base: dict, point: dict, base_dir: Path) -> config.ScenarioConfig:
    """The scenario of a point (the base's alone for point {}); errors name
    the field, and the point for a swept one."""
    labels = {p: p for p in point}  # a swept field by its path
    try:
        return config.load(
            base,
            point,
            labels=labels,
            table="base.",
            base_dir=base_dir,
            override_dir=base_dir,  # a swept file is relative to the spec too
            allow_name=False,
        )
    except config.ConfigError as e:
        msg = str(e)
        # the point at the end, also for an error of the base's fields
        # that a swept value caused
        raise SpecError(msg + _where(point)) from None


def plan(raw: dict, *, base_dir: str | Path = ".") -> Plan:
    """Validate a parsed spec and expand it into points and episodes."""
    base_dir = Path(base_dir)
    unknown = sorted(set(raw) - set(TOP_KEYS))
    if unknown:
        if set(unknown) <= {"name", *config.SECTIONS} and not set(raw) & set(TOP_KEYS):
            raise SpecError(
                f"a scenario file, not a sweep spec (it has {unknown[0]!r}, no "
                "grid or random): run it with `khr3hv run FILE`"
            )
        if "seed" in unknown:
            raise SpecError(
                "seed: a sweep's first episode seed is [base.run] seed (a "
                "swept one run.seed); random.seed seeds the random draws"
            )
        raise SpecError(
            f"unknown top-level field(s) {unknown}"
            f"{did_you_mean(unknown[0], TOP_KEYS)}; allowed: {list(TOP_KEYS)}"
        )
    per = _check_int("episodes_per_point", raw.get("episodes_per_point", 1), 1, 100_000)
    chunk = _check_int("chunk_size", raw.get("chunk_size", DEFAULT_CHUNK), 1, 4096)
    base = raw.get("base", {})
    if not isinstance(base, dict):
        raise SpecError("base must be a table (a scenario: terrain, sensor, ...)")
    _scenario(base, {}, base_dir)  # the base alone must be a valid scenario

    allowed = config.paths()  # the fields a sweep may set
    grid_raw = raw.get("grid", {})
    if not isinstance(grid_raw, dict):
        raise SpecError("grid must be a table of field = [values]")
    grid = []
    for p, vals in _flatten(grid_raw, "", lambda v: False):
        _check_path("grid", p, allowed)
        if not isinstance(vals, list) or not vals:
            raise SpecError(f"grid field {p!r} = {vals!r}: must be a non-empty list")
        grid.append([p, vals])

    rnd_raw = raw.get("random", {})
    if not isinstance(rnd_raw, dict):
        raise SpecError("random must be a table")
    rnd_raw = dict(rnd_raw)
    n_random = _check_int("random.n", rnd_raw.pop("n", 0), 0, 1_000_000)
    rseed = _check_int("random.seed", rnd_raw.pop("seed", 0), 0, 2**31 - 1)
    ranges = []
    for p, r in _flatten(rnd_raw, "", _is_range):
        _check_path("random", p, allowed)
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
        "chunk_size": chunk,
        "base": copy.deepcopy(base),
        "grid": grid,
        "random": {"n": n_random, "seed": rseed, "ranges": ranges},
    }
    # the hash covers the spec and what each point resolves to: the content
    # of the terrain and sensor files it names (however nested), not where
    # they lie
    sha = hashlib.sha256(
        json.dumps(canonical, sort_keys=True, separators=(",", ":")).encode()
    )

    # sized from the axis lengths first: the product itself can outgrow memory
    npoints = math.prod(len(v) for _, v in grid) * (n_random if ranges else 1)
    if npoints > MAX_POINTS:
        raise SpecError(
            f"{npoints} points ({' x '.join(str(len(v)) for _, v in grid) or '1'}"
            f" grid{f' x random.n = {n_random}' if ranges else ''}): must be "
            f"<= {MAX_POINTS} (each point is checked before the sweep starts); "
            "split it into several sweeps, or sample the space with [random]"
        )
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
    episodes: list[Episode] = []
    durations = []
    for i, c in enumerate(combos):
        sc = _scenario(base, c, base_dir)
        cfg = sc.episode_config()
        sha.update(repr(cfg).encode())
        durations.append(cfg.duration)
        key = _batch_key(cfg)
        s0 = sc.run.seed  # a point's episodes: seeds s0, s0 + 1, ...
        if s0 + per - 1 > config.SEED_MAX:
            raise SpecError(
                f"run.seed = {s0} is out of range: its {per} episodes' seeds "
                f"would pass {config.SEED_MAX}; must be <= "
                f"{config.SEED_MAX - per + 1} with episodes_per_point = {per}"
                f"{_where(c)}"
            )
        episodes += [Episode(i, j, s0 + j, cfg, key) for j in range(per)]
    # configs that can share a Batch run next to each other
    order = {k: n for n, k in enumerate(dict.fromkeys(e.key for e in episodes))}
    episodes.sort(key=lambda e: (order[e.key], e.point, e.index))
    return Plan(canonical, sha.hexdigest(), paths, combos, episodes, chunk, durations)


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
