"""Scenarios: resolve one (defaults, a TOML file, options), check its run
fields, and execute it into a run directory (Rerun recording, summary.json,
plots). The `khr3hv run` command line is khr3hv.run_cmd.

A scenario is the default one (smooth-hard, table2, 10 s, seed 0), changed by
a TOML file and then by command-line options (docs/cli.md has the schema):

    name = "my-run"                   # optional output name
    terrain = "smooth-soft"           # preset or .toml path, or a table:
    [terrain]  preset = "smooth-soft", stiffness = 8000   (or kind = ...)
    [sensor]   preset = "a201-khr3hv", pads = "single"
    [controller] name = "table2", v_ref = 0.75, ...       (config fields)
    [adc]      bits, full_scale, period, noise
    [run]      duration, seed, perturb_xy, perturb_yaw, vary_terrain_seed
"""

from __future__ import annotations

import dataclasses
import fcntl
import glob
import json
import math
import numbers
import os
import shutil
import signal
import socket
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

from khr3hv.cli import did_you_mean

# The [run] fields and their limits: (type, low, high, low included, unit).
# The one definition: episode.run checks its config and seeds against it too.
# perturb_yaw goes to pi, as khr3hv.sweep and khr3hv.envs allow.
RUN_FIELDS: dict[str, tuple] = {
    "duration": (float, 0.0, 3600.0, False, "s"),
    "seed": (int, 0, None, True, ""),
    "perturb_xy": (float, 0.0, 0.05, True, "m"),
    "perturb_yaw": (float, 0.0, math.pi, True, "rad"),
    "vary_terrain_seed": (bool, None, None, None, ""),
}
URL_SCHEMES = ("rerun://", "rerun+http://", "rerun+https://")
SECTIONS = ("name", "terrain", "sensor", "controller", "adc", "run")
PADS = ("single", "quad")
DEFAULTS = {
    "terrain": "smooth-hard",
    "controller": "table2",
    "duration": 10.0,
    "seed": 0,
}


class ScenarioError(ValueError):
    """A bad option or scenario field; the message names it."""


@dataclasses.dataclass
class Scenario:
    """A resolved scenario: episode config, seed, name and its description."""

    config: Any  # episode.EpisodeConfig
    seed: int
    name: str
    resolved: dict


def allowed(key: str) -> str:
    """RUN_FIELDS[key] in words, e.g. "in (0, 3600] s"."""
    kind, lo, hi, closed, unit = RUN_FIELDS[key]
    if kind is bool:
        return "true or false"
    if kind is int:
        return f"an integer >= {lo}"
    top = "pi" if hi == math.pi else f"{hi:g}"
    return f"in {'[' if closed else '('}{lo:g}, {top}] {unit}"


def check_run(key: str, value: Any, where: str = "", name: str | None = None):
    """value as run field `key` (an int, float or bool), or a ScenarioError
    naming it (`where` + name, default the key) and its allowed values."""
    kind, lo, hi, closed, _ = RUN_FIELDS[key]
    bad = ScenarioError(f"{where}{name or key} = {value!r}: must be {allowed(key)}")
    if kind is bool:
        if not isinstance(value, bool):
            raise bad
        return value
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise bad
    out = ScenarioError(
        f"{where}{name or key} = {value!r} is out of range: must be {allowed(key)}"
    )
    if kind is int:
        if not isinstance(value, numbers.Integral):
            raise bad
        if value < lo:
            raise out
        return int(value)
    v = float(value)
    if not (math.isfinite(v) and (lo <= v if closed else lo < v) and v <= hi):
        raise out
    return v


def check_ticks(duration: float, period: float, where: str = "") -> None:
    """An episode steps whole control periods: any other duration would be
    simulated rounded, so it is an error."""
    n = round(duration / period)
    if n < 1 or abs(n * period - duration) > 1e-9:
        raise ScenarioError(
            f"{where}duration = {duration!r}: must be a whole number of control "
            f"periods (adc period {period:g} s), e.g. {max(n, 1) * period:g}"
        )


def _table(d: Any, section: str, where: str) -> dict:
    if not isinstance(d, dict):
        raise ScenarioError(f"{where}[{section}] must be a table, got {d!r}")
    return dict(d)


def _unknown(d: dict, allowed, section: str, where: str) -> None:
    extra = sorted(set(d) - set(allowed))
    if extra:
        raise ScenarioError(
            f"{where}[{section}] unknown field {extra[0]!r}"
            f"{did_you_mean(extra[0], allowed)}; allowed: "
            f"{', '.join(sorted(allowed))}"
        )


# top-level keys of a sweep spec (khr3hv.sweep.TOP_KEYS) that a scenario lacks
_SWEEP_KEYS = ("grid", "random", "base", "episodes_per_point", "chunk_size")


def load_toml(path: str | Path) -> dict:
    """The raw tables of a scenario TOML file (checked for unknown sections)."""
    from khr3hv.fields import read_toml

    path = Path(path)
    d = read_toml(path, "scenario file", "a scenario file", ScenarioError)
    extra = sorted(set(d) - set(SECTIONS))
    if extra:
        if set(d) & set(_SWEEP_KEYS):
            raise ScenarioError(
                f"{path.name}: a sweep spec, not a scenario file (it has "
                f"{sorted(set(d) & set(_SWEEP_KEYS))[0]!r}): run it with "
                "`khr3hv sweep FILE --out DIR`"
            )
        raise ScenarioError(
            f"{path.name}: unknown field {extra[0]!r}"
            f"{did_you_mean(extra[0], SECTIONS)}; allowed: {', '.join(SECTIONS)}"
        )
    d["_dir"] = str(path.parent)
    d["_file"] = path.name
    return d


def _terrain(spec: Any, base_dir: str, where: str):
    """(label, Terrain) from a preset name, a .toml path or a table."""
    from khr3hv import terrains

    try:
        if isinstance(spec, str):
            if spec.endswith(".toml"):
                p = Path(spec)
                if not p.is_absolute() and base_dir and not p.exists():
                    p = Path(base_dir) / p
                if not p.is_file():
                    raise ScenarioError(f"{where}terrain file {spec!r} does not exist")
                return p.stem, terrains.load_toml(p)
            if spec not in terrains.PRESETS:
                raise ScenarioError(
                    f"{where}terrain = {spec!r} is unknown"
                    f"{did_you_mean(spec, terrains.names())}: must be a .toml file "
                    f"or one of {terrains.names()}"
                )
            return spec, terrains.preset(spec)
        d = _table(spec, "terrain", where)
        if "preset" in d:
            name = d.pop("preset")
            if not isinstance(name, str):
                raise ScenarioError(
                    f"{where}[terrain] preset = {name!r}: must be a preset name "
                    f"or a .toml path, one of {terrains.names()}"
                )
            base = _terrain(name, base_dir, where)[1]
            if "kind" in d and d.pop("kind") != base.kind:
                raise ScenarioError(
                    f"{where}[terrain] kind must match preset kind {base.kind!r}"
                )
            fields = {**base.metadata(), **d}
            fields.pop("effective_plate_mass", None)
            label = name if not d else f"{name}-custom"
            return label, terrains.from_dict(fields, where=f"{where}[terrain]")
        t = terrains.from_dict(d, where=f"{where}[terrain]", base_dir=base_dir)
        return t.kind, t
    except ScenarioError:
        raise
    except (ValueError, TypeError, KeyError) as e:
        raise ScenarioError(f"{where}terrain: {e}") from None


def _dataclass(cls, fields: dict, section: str, where: str):
    from khr3hv.fields import check_numbers

    allowed = [f.name for f in dataclasses.fields(cls)]
    _unknown(fields, allowed, section, where)
    try:
        check_numbers(cls, fields, f"{where}[{section}] ")
    except ValueError as e:
        raise ScenarioError(str(e)) from None
    try:
        return cls(**fields)
    except (ValueError, TypeError) as e:
        raise ScenarioError(f"{where}[{section}] {e}") from None


def resolve(toml: dict | None = None, **options: Any) -> Scenario:
    """A Scenario from TOML tables (load_toml) and options that override them:
    terrain, controller, duration, seed, v_ref (or its old name vref), sensor,
    pads, name (None: unset)."""
    from khr3hv import controllers, episode, sensor, terrains
    from khr3hv.mcu import ADCConfig

    toml = dict(toml or {})
    where = f"{toml.pop('_file')}: " if "_file" in toml else ""
    base_dir = toml.pop("_dir", "")
    opts = {k: v for k, v in options.items() if v is not None}

    # terrain
    if "terrain" in opts:
        label, terrain = _terrain(opts["terrain"], "", "--")
    else:
        label, terrain = _terrain(
            toml.get("terrain", DEFAULTS["terrain"]), base_dir, where
        )

    # sensor
    sd = _table(toml.get("sensor", {}), "sensor", where)
    _unknown(sd, ("preset", "pads"), "sensor", where)
    s_preset = opts.get("sensor", sd.get("preset", sensor.DEFAULT_PRESET))
    src = "--sensor" if "sensor" in opts else f"{where}[sensor] preset"
    if not isinstance(s_preset, str):
        raise ScenarioError(
            f"{src} = {s_preset!r}: must be a preset name or a sensor .toml file, "
            f"one of {sorted(sensor.PRESETS)}"
        )
    if s_preset.endswith(".toml"):
        # a fitted preset (khr3hv fit --out), relative to the scenario file
        from khr3hv.fit import load_sensor_toml

        path = Path(s_preset)
        if "sensor" not in opts and not path.is_absolute():
            path = Path(base_dir) / path
        try:
            s_params = load_sensor_toml(path)
        except OSError as e:
            raise ScenarioError(f"{src} = {s_preset!r}: {e.strerror}") from None
        except ValueError as e:
            raise ScenarioError(f"{src}: {e}") from None
    elif s_preset in sensor.PRESETS:
        s_params = sensor.preset(s_preset)
    else:
        raise ScenarioError(
            f"{src} = {s_preset!r} is unknown{did_you_mean(s_preset, sensor.PRESETS)}"
            f": must be one of {sorted(sensor.PRESETS)} or a sensor .toml file"
        )
    pads = opts.get("pads", sd.get("pads", "single"))
    if pads not in PADS:
        src = "--pads" if "pads" in opts else f"{where}[sensor] pads"
        raise ScenarioError(
            f"{src} = {pads!r}{did_you_mean(pads, PADS)}: must be 'single' or 'quad'"
        )

    # controller
    cd = _table(toml.get("controller", {}), "controller", where)
    cname = opts.get("controller", cd.pop("name", DEFAULTS["controller"]))
    cd.pop("name", None)
    if cname not in controllers.names():
        src = "--controller" if "controller" in opts else f"{where}[controller] name"
        raise ScenarioError(
            f"{src} = {cname!r} is unknown{did_you_mean(cname, controllers.names())}"
            f": must be one of {controllers.names()}"
        )
    cls = controllers.config_class(cname)
    # v_ref is --v-ref; vref, the old spelling --vref, still works
    for key, flag in (("vref", "--vref"), ("v_ref", "--v-ref")):
        if key not in opts:
            continue
        if "v_ref" not in {f.name for f in dataclasses.fields(cls)}:
            raise ScenarioError(f"{flag}: controller {cname!r} has no v_ref threshold")
        v = opts[key]
        if not (math.isfinite(v) and 0 < v < 5):
            raise ScenarioError(f"{flag} = {v!r}: must be in (0, 5) V")
        cd["v_ref"] = float(v)
    ccfg = _dataclass(cls, cd, "controller", where)

    # adc
    ad = _table(toml.get("adc", {}), "adc", where)
    adc = _dataclass(ADCConfig, ad, "adc", where)
    dt = terrains.DESIGN_TIMESTEP  # the model's physics step
    if abs(round(adc.period / dt) * dt - adc.period) > 1e-9:
        raise ScenarioError(
            f"{where}[adc] period = {adc.period!r}: must be a multiple of the "
            f"{dt:g} s physics timestep"
        )

    # run
    rd = _table(toml.get("run", {}), "run", where)
    _unknown(rd, RUN_FIELDS, "run", where)
    run = {"duration": DEFAULTS["duration"], "seed": DEFAULTS["seed"]}
    for k, v in rd.items():
        run[k] = check_run(k, v, f"{where}[run] ")
    for k in ("duration", "seed"):
        if k in opts:
            run[k] = check_run(k, opts[k], "--")
    check_ticks(
        run["duration"], adc.period, "--" if "duration" in opts else f"{where}[run] "
    )
    seed = run.pop("seed")

    try:
        cfg = episode.EpisodeConfig(
            terrain=terrain,
            controller=cname,
            controller_config=ccfg,
            adc=adc,
            sensor=s_params,
            pads=pads,
            **run,
        )
    except (TypeError, ValueError) as e:
        raise ScenarioError(str(e)) from None
    name = opts.get("name", toml.get("name"))
    if name is not None:
        check_name(name, "--name" if "name" in opts else f"{where}name")
    name = name or f"{label}-{cname}-s{seed}"
    resolved = {
        "name": name,
        "terrain": {"label": label, **_terrain_meta(cfg, terrain, seed)},
        "sensor": {
            "preset": str(s_preset),
            "pads": pads,
            "params": dataclasses.asdict(s_params),
        },
        "controller": {"name": cname, **dataclasses.asdict(ccfg)},
        "adc": dataclasses.asdict(adc),
        "run": {
            "duration": cfg.duration,
            "seed": seed,
            "perturb_xy": cfg.perturb_xy,
            "perturb_yaw": cfg.perturb_yaw,
            "vary_terrain_seed": cfg.vary_terrain_seed,
        },
    }
    return Scenario(config=cfg, seed=seed, name=name, resolved=resolved)


def check_name(name: Any, src: str) -> None:
    if not isinstance(name, str) or not name or "/" in name or name.startswith("."):
        raise ScenarioError(
            f"{src} = {name!r}: must be a non-empty file name (no '/', "
            "not starting with '.')"
        )


def _terrain_meta(cfg, terrain, seed: int) -> dict:
    from khr3hv import terrains

    t = terrains.replace(terrain, seed=seed) if cfg.vary_terrain_seed else terrain
    return t.metadata()


# -- outputs -------------------------------------------------------------------


def _num(x: Any) -> Any:
    x = x.item() if hasattr(x, "item") else x
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def summary_from_metrics(m: dict) -> dict:
    """The metric part of summary.json from one episode's metric values."""
    return {
        "fell": bool(_num(m["fell"])),
        "fall_time_s": _num(float(m["fall_time_s"])),
        "steps": int(_num(m["steps"])),
        "distance_m": _num(float(m["distance_m"])),
        "mean_step_s": _num(float(m["mean_step_s"])),
        "mean_transit_delay_s": _num(float(m["mean_transit_delay_s"])),
        "mean_land_speed_m_s": _num(float(m["mean_land_speed_m_s"])),
        "peak_force_n": {
            "left": _num(float(m["peak_force_l_n"])),
            "right": _num(float(m["peak_force_r_n"])),
        },
    }


def versions() -> dict:
    import mujoco
    import numpy

    import khr3hv

    out = {
        "khr3hv": khr3hv.__version__,
        "mujoco": mujoco.__version__,
        "numpy": numpy.__version__,
        "python": sys.version.split()[0],
    }
    try:
        import rerun

        out["rerun"] = rerun.__version__
    except ImportError:
        pass
    return out


def format_table(s: dict) -> str:
    def f(v, unit=""):
        if v is None:
            return "-"
        if isinstance(v, bool):
            return "yes" if v else "no"
        if isinstance(v, float):
            return f"{v:.4g}{unit}"
        return f"{v}{unit}"

    pk = s["peak_force_n"]
    rows = [
        ("fell", f(s["fell"])),
        ("fall time", f(s["fall_time_s"], " s")),
        ("steps", f(s["steps"])),
        ("distance", f(s["distance_m"], " m")),
        ("mean step", f(s["mean_step_s"], " s")),
        ("mean transit delay", f(s["mean_transit_delay_s"], " s")),
        ("peak force L / R", f"{f(pk['left'], ' N')} / {f(pk['right'], ' N')}"),
    ]
    w = max(len(r[0]) for r in rows)
    return "\n".join(f"  {a:<{w}}  {b}" for a, b in rows)


def hms(seconds: float) -> str:
    """H:MM:SS of a duration (time left in progress lines)."""
    s = max(0, round(seconds))
    return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}"


class Progress:
    """Simulated time done, with the wall-clock time left, on stderr: a \\r
    bar on a terminal; otherwise a line at 25, 50 and 75 % and one at 100 %
    when the episode is done."""

    def __init__(self, total: float, stream=None, tty: bool | None = None):
        self.total, self.stream = total, stream or sys.stderr
        self.tty = self.stream.isatty() if tty is None else tty
        self.last = -1
        self.t0 = time.monotonic()

    def _left(self, frac: float) -> str:
        if frac >= 1.0:
            return "0:00:00 left"
        if frac < 0.01:  # too early for an estimate
            return "? left"
        wall = time.monotonic() - self.t0
        return f"{hms(wall * (1 - frac) / frac)} left"

    def _line(self, t: float, frac: float) -> str:
        return (
            f"{int(frac * 100):3d}%  t = {t:6.2f} / {self.total:g} s, "
            f"{self._left(frac)}"
        )

    def __call__(self, t: float) -> None:
        frac = min(1.0, (t + 1e-9) / self.total) if self.total > 0 else 1.0
        if self.tty:
            pct = int(frac * 100)
            if pct != self.last:
                self.last = pct
                bar = "#" * (pct // 4)
                self.stream.write(f"\r  [{bar:<25}] {self._line(t, frac)}")
                self.stream.flush()
        else:
            q = int(frac * 4)  # a line at 25, 50, 75 %; done() writes 100 %
            if q != self.last and 0 < q < 4:
                self.last = q
                print(f"  {self._line(t, frac)}", file=self.stream)

    def done(self) -> None:
        """The episode finished: show 100 % (the last tick may fall short
        of it by one control period)."""
        line = self._line(self.total, 1.0)
        if self.tty:
            self.stream.write(f"\r  [{'#' * 25}] {line}\n")
        else:
            print(f"  {line}", file=self.stream)
        self.stream.flush()


def earlier_run(out: Path) -> str | None:
    """Why directory `out` is not an earlier run's output (None: it is one,
    so --force may replace it): its entries must be only the files a run
    writes, among them a summary.json of this program."""
    from khr3hv import plots

    allowed = {"recording.rrd", "summary.json", *plots.FILES}
    entries = sorted(p.name for p in out.iterdir())
    extra = [n for n in entries if n not in allowed or not (out / n).is_file()]
    if extra:
        return f"it holds {extra[0]!r}, which a run does not write"
    if "summary.json" not in entries:
        return "it has no summary.json"
    try:
        s = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return "its summary.json is not a khr3hv run summary"
    ok = (
        isinstance(s, dict)
        and isinstance(s.get("scenario"), dict)
        and isinstance(s.get("versions"), dict)
        and "khr3hv" in s["versions"]
        and isinstance(s.get("files"), list)
        and set(entries) <= {f for f in s["files"] if isinstance(f, str)}
    )
    return None if ok else "its summary.json is not a khr3hv run summary"


def check_replaceable(out: Path) -> None:
    """Refuse --force on anything but an earlier run's output directory."""
    if out.is_symlink() or not out.is_dir():
        raise ScenarioError(f"--out {str(out)!r} exists and is not a directory")
    here = Path.cwd().resolve()
    target = out.resolve()
    if target == here or target in here.parents:
        raise ScenarioError(
            f"--out {str(out)!r} is the current directory or holds it: "
            "--force never replaces it; choose a new directory"
        )
    why = earlier_run(out)
    if why is not None:
        raise ScenarioError(
            f"--force: {str(out)!r} is not an earlier khr3hv run ({why}); it "
            "was left untouched: pass --out NEW_DIR, or remove it yourself"
        )


def check_out_path(out: Path, option: str = "--out") -> None:
    """Refuse, before any work, an output directory that cannot be created:
    a NUL byte in it, an existing parent that is not a directory, or one we
    may not write into."""
    s = str(out)
    if "\0" in s:
        raise ScenarioError(f"{option} {s!r}: a path must not contain a NUL byte")
    try:
        parent = out.parent
        while not parent.exists() and parent != parent.parent:
            parent = parent.parent
        if not parent.is_dir():
            raise ScenarioError(
                f"{option} {s!r}: {str(parent)!r} is a file, not a directory"
            )
        if not os.access(parent, os.W_OK | os.X_OK):
            raise ScenarioError(
                f"{option} {s!r}: cannot create it, {str(parent)!r} is not writable"
            )
    except OSError as e:
        raise ScenarioError(f"{option} {s!r}: {e.strerror}") from None


def execute(
    sc: Scenario,
    out: Path,
    *,
    rerun: bool = True,
    spawn: bool = False,
    connect: str | None = None,
    plots: bool = True,
    force: bool = False,
    progress: Progress | None = None,
) -> dict:
    """Run the scenario and write out/ {recording.rrd, summary.json, plots};
    written to a temporary sibling directory that is renamed into place."""
    from khr3hv import episode, recording

    out.parent.mkdir(parents=True, exist_ok=True)
    remove_stale_tmp(out)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.tmp-", dir=out.parent))
    owner = old = None
    try:
        owner = _own(tmp)
        mask = os.umask(0)
        os.umask(mask)
        os.chmod(tmp, 0o777 & ~mask)  # mkdtemp makes it private
        log = rec = None
        v_ref = episode.metric_v_ref(sc.config.controller_config)
        if rerun:
            rec = recording.open_stream(
                path=tmp / "recording.rrd", spawn=spawn, connect=connect
            )
            log = recording.RerunLog(rec, v_ref=v_ref, scenario=sc.resolved)
        R = recording.Recorder(
            pads=sc.config.pads, adc_lsb=sc.config.adc.lsb, log=log, progress=progress
        )
        t0 = time.perf_counter()
        result = episode.run(sc.config, seeds=[sc.seed], on_tick=R)
        R.finish()
        wall = time.perf_counter() - t0
        if progress is not None:
            progress.done()
        if rec is not None:
            # an unreachable viewer must not hang the run; the file is local
            try:
                rec.flush(timeout_sec=10.0 if (spawn or connect) else 1e38)
            except RuntimeError as e:
                print(f"khr3hv run: warning: viewer: {e}", file=sys.stderr)
            rec.disconnect()
        m = {k: v[0] for k, v in result.metrics.items()}
        summary = {
            "scenario": sc.resolved,
            **summary_from_metrics(m),
            "diverged": bool(m["diverged"]),
            "warned": bool(m["warned"]),
            "sim_duration_s": float(sc.config.duration),
            "wall_time_s": wall,
            "versions": versions(),
            "files": [],
        }
        files = ["summary.json"]
        if rerun:
            files.append("recording.rrd")
        if plots:
            from khr3hv import plots as plots_mod

            files += [
                p.name
                for p in plots_mod.plot_run(R.arrays(), tmp, v_ref=v_ref, title=sc.name)
            ]
        summary["files"] = sorted(files)
        with open(tmp / "summary.json", "w") as f:
            json.dump(summary, f, indent=2)
            f.write("\n")
        if out.is_symlink() or out.exists():
            if not force:
                raise ScenarioError(f"output directory {str(out)!r} appeared meanwhile")
            # checked again: it may have changed while the episode ran
            check_replaceable(out)
            print(
                f"khr3hv run: --force: replacing the earlier run in {str(out)!r} "
                f"({', '.join(sorted(p.name for p in out.iterdir()))})",
                file=sys.stderr,
            )
            old = out.with_name(f".{out.name}.old-{os.getpid()}")
            out.rename(old)
        # the lock file goes before the rename: a run's output holds none
        (tmp / OWNER_FILE).unlink()
        tmp.rename(out)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
        return summary
    except BaseException:
        Interrupts.shield_current()  # a second Ctrl-C must not stop the cleanup
        if old is not None and not (out.is_symlink() or out.exists()):
            old.rename(out)  # stopped between the two renames: put it back
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    finally:
        if owner is not None:
            os.close(owner)


OWNER_FILE = ".owner"


def _own(tmp: Path) -> int:
    """Lock tmp/OWNER_FILE for this process's life (the kernel drops the lock
    when it dies, SIGKILL included), with our pid and host in it."""
    part = tmp / f"{OWNER_FILE}.part"
    fd = os.open(part, os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        os.write(fd, f"{os.getpid()} {socket.gethostname()}\n".encode())
        # renamed once locked: no other run can find it unlocked while we live
        part.rename(tmp / OWNER_FILE)
    except BaseException:
        os.close(fd)
        raise
    return fd


def remove_stale_tmp(out: Path) -> list[Path]:
    """Remove the temporary directories (.NAME.tmp-*) beside out that killed
    runs left: only those whose owner lock is free, so whose run is dead.
    One without an owner file (being created, or not ours) is left alone."""
    removed = []
    try:
        found = sorted(out.parent.glob(f".{glob.escape(out.name)}.tmp-*"))
    except OSError:
        return removed
    for d in found:
        try:
            if d.is_symlink() or not d.is_dir():
                continue
            fd = os.open(d / OWNER_FILE, os.O_RDONLY | os.O_NOFOLLOW)
        except OSError:
            continue
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)  # held: its run is alive (or flock is not supported)
            continue
        try:
            who = os.pread(fd, 200, 0).decode(errors="replace").split()
            shutil.rmtree(d, ignore_errors=True)
            removed.append(d)
            pid = f" (pid {who[0]})" if who else ""
            print(
                f"khr3hv run: removed {d.name!r}, left by a killed run{pid}",
                file=sys.stderr,
            )
        finally:
            os.close(fd)
    return removed


class Interrupted(KeyboardInterrupt):
    """SIGINT or SIGTERM while a command runs; it exits 128 + signum."""

    def __init__(self, signum: int):
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


class Interrupts:
    """While active, SIGINT and SIGTERM raise Interrupted in the main thread,
    and the first signal's number stays in .signum however the exception
    surfaces: a library may wrap it in another error or swallow it (one
    raised in a __del__), so the exit code comes from .signum, not from the
    exception, and check() raises a swallowed one at the next safe point.
    After shield(), signals are only recorded, so cleanup runs to its end."""

    _current: Interrupts | None = None

    def __init__(self):
        self.signum: int | None = None
        self.shielded = False
        self._old: dict = {}

    def _handle(self, signum, frame):
        if self.signum is None:
            self.signum = signum
        if not self.shielded:
            raise Interrupted(signum)

    @property
    def code(self) -> int:
        return 128 + (self.signum or signal.SIGINT)

    def check(self) -> None:
        if self.signum is not None and not self.shielded:
            raise Interrupted(self.signum)

    def shield(self) -> None:
        self.shielded = True

    @classmethod
    def check_current(cls) -> None:
        if cls._current is not None:
            cls._current.check()

    @classmethod
    def shield_current(cls) -> None:
        if cls._current is not None:
            cls._current.shield()

    @classmethod
    def reinstall_current(cls) -> None:
        """Take SIGINT and SIGTERM back from a library that set its own
        (ray.init makes SIGTERM exit 15)."""
        cur = cls._current
        if cur is not None and threading.current_thread() is threading.main_thread():
            for s in (signal.SIGINT, signal.SIGTERM):
                signal.signal(s, cur._handle)

    def __enter__(self) -> Interrupts:
        # handlers can be set in the main thread only (in-process callers)
        if threading.current_thread() is threading.main_thread():
            for s in (signal.SIGINT, signal.SIGTERM):
                self._old[s] = signal.signal(s, self._handle)
        self._prev, Interrupts._current = Interrupts._current, self
        return self

    def __exit__(self, *exc) -> None:
        Interrupts._current = self._prev
        for s, h in self._old.items():
            signal.signal(s, signal.SIG_DFL if h is None else h)
