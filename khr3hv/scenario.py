"""Scenarios: resolve one (defaults, a TOML file, options) into a checked
khr3hv.config.ScenarioConfig, and execute it into a run directory (Rerun
recording, summary.json, plots). The `khr3hv run` command line is
khr3hv.cli.run; its scenario options are options() here.

A scenario is the default one (smooth-hard, table2, 10 s, seed 0), changed by
a TOML file and then by command-line options (docs/cli.md has the schema):

    name = "my-run"                   # optional output name
    terrain = "smooth-soft"           # preset or .toml path, or a table:
    [terrain]  preset = "smooth-soft", stiffness = 8000   (or kind = ...)
    [sensor]   preset = "a201-khr3hv", pads = "single", SensorParams fields
    [controller] name = "table2", v_ref = 0.75, ...       (config fields)
    [adc]      bits, full_scale, period, noise
    [run]      duration, seed, perturb_xy, perturb_yaw, vary_terrain_seed
"""

from __future__ import annotations

import dataclasses
import fcntl
import functools
import glob
import json
import math
import os
import shutil
import socket
import sys
import tempfile
import time
import warnings
from importlib import metadata
from pathlib import Path
from typing import Any

from khr3hv import config
from khr3hv.interrupts import Interrupts

URL_SCHEMES = ("rerun://", "rerun+http://", "rerun+https://")
SECTIONS = ("name", *config.SECTIONS)

# A scenario error is a configuration error: one kind, one message style.
ScenarioError = config.ConfigError


class RunWarning(UserWarning):
    """A fault execute() ran on through (a viewer that went away, a figure not
    drawn); `khr3hv run` prints it as `khr3hv run: warning: MESSAGE`."""


class RunNote(UserWarning):
    """What execute() did beyond its output that the user should hear of (an
    earlier run replaced, a killed run's files removed); `khr3hv run` prints
    it as `khr3hv run: MESSAGE`."""


@dataclasses.dataclass(frozen=True)
class Option:
    """A command-line option of `run` that sets a scenario field."""

    flag: str  # "--duration"
    path: str  # "run.duration"; a section name sets the whole section
    help: str
    kind: type = str  # str, float, int or bool


def options() -> dict[str, Option]:
    """The scenario options of `khr3hv run`, by keyword: the run fields'
    come from config.RunConfig (one flag per field), the others name the
    field of a section they set."""
    out = {
        "terrain": Option("--terrain", "terrain", "terrain preset name or .toml file"),
        "controller": Option(
            "--controller", "controller.name", "controller name (`khr3hv list`; table2)"
        ),
        "v_ref": _declared("--v-ref", "controller.v_ref", "table2: "),
        "balance": _declared("--balance", "controller.balance"),
        "sensor": Option("--sensor", "sensor.preset", "sensor preset or .toml file"),
        "pads": Option("--pads", "sensor.pads", "foot pads: single or quad"),
        "name": Option(
            "--name",
            "name",
            "run name (default <terrain>-<controller>[-imu]-s<seed>)",
        ),
    }
    for f in dataclasses.fields(config.RunConfig):
        out[f.name] = _declared("--" + f.name.replace("_", "-"), f"run.{f.name}")
    return out


def _declared(flag: str, path: str, lead: str = "") -> Option:
    """The option of a declared field: its help and allowed values."""
    lim = config.field_limit(path)
    words = lim.words().removeprefix("in ")
    return Option(flag, path, f"{lead}{lim.help} ({words})", lim.kind)


@dataclasses.dataclass
class Scenario:
    """A resolved scenario: its configuration and the episode config that
    runs it."""

    spec: config.ScenarioConfig
    config: Any  # episode.EpisodeConfig

    @property
    def seed(self) -> int:
        return self.spec.run.seed

    @property
    def name(self) -> str:
        return self.spec.name

    @functools.cached_property
    def resolved(self) -> dict:
        """spec.describe(), built once (summary.json and the recording)."""
        return self.spec.describe()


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
            f"{config.near_miss(extra[0], SECTIONS)}; allowed: {', '.join(SECTIONS)}"
        )
    d["_dir"] = str(path.parent)
    d["_file"] = path.name
    return d


def resolve(toml: dict | None = None, **values: Any) -> Scenario:
    """A Scenario from TOML tables (load_toml) and options that override them,
    by options() keyword (terrain, controller, v_ref, duration, seed, ...).
    None leaves a field unset."""
    toml = dict(toml or {})
    where = f"{toml.pop('_file')}: " if "_file" in toml else ""
    base_dir = toml.pop("_dir", "")
    opts = options()
    overrides, labels = {}, {}
    for key, v in values.items():
        if v is None:
            continue
        if key not in opts:
            raise TypeError(f"resolve() got an unknown option {key!r}")
        overrides[opts[key].path] = v
        labels[opts[key].path] = opts[key].flag
    spec = config.load(toml, overrides, labels=labels, where=where, base_dir=base_dir)
    return Scenario(spec=spec, config=spec.episode_config())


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
    try:  # read from its metadata: importing Rerun costs a third of a second
        out["rerun"] = metadata.version("rerun-sdk")
    except metadata.PackageNotFoundError:
        pass
    return out


def format_table(s: dict, extra: tuple[tuple[str, str], ...] = ()) -> str:
    """The summary as aligned rows, then `extra` (label, text) rows."""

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
        *extra,
    ]
    w = max(len(r[0]) for r in rows)
    return "\n".join(f"  {a:<{w}}  {b}" for a, b in rows)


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
    if out.is_symlink():
        dangling = "" if out.exists() else ", dangling,"
        raise ScenarioError(
            f"--out {str(out)!r} is a symbolic link{dangling} to "
            f"{os.readlink(out)!r}: --force never replaces a link; pass the "
            "directory itself or a new one"
        )
    if not out.is_dir():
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
    progress=None,
) -> dict:
    """Run the scenario and write out/ {recording.rrd, summary.json, plots};
    written to a temporary sibling directory that is renamed into place.
    What it has to tell on the way it warns, as it happens: RunWarning,
    RunNote."""
    from khr3hv import background, episode, ticks
    from khr3hv.recording.log import RerunLog, open_stream

    bg = None
    if (rerun or plots) and background.available():
        # started first: they import Rerun and matplotlib while we set up,
        # and hold none of the files opened below (the owner lock); where
        # the system refuses a process, this one writes the outputs
        try:
            bg = background.Background(rerun=rerun, plots=plots)
        except OSError:
            bg = None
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
            stream = {"path": tmp / "recording.rrd", "spawn": spawn, "connect": connect}
            log_kw = {"v_ref": v_ref, "scenario": sc.resolved}
            if bg is not None:
                bg.open(stream=stream, log=log_kw)
                log = bg.log
            else:
                rec = open_stream(**stream)
                log = RerunLog(rec, **log_kw)
        # the ticks are buffered for the recording and the figures only: a
        # run without either keeps none (a tenth of its Python per tick)
        R = on_tick = None
        if rerun or plots:
            R = on_tick = ticks.Recorder(
                pads=sc.config.pads,
                adc_lsb=sc.config.adc.lsb,
                log=log,
                progress=progress,
            )
        elif progress is not None:

            def on_tick(tick) -> None:  # the progress line only
                progress(tick.t)

        t0 = time.perf_counter()
        result = episode.run(sc.config, seeds=[sc.seed], on_tick=on_tick)
        if R is not None:
            R.finish()
        wall = time.perf_counter() - t0
        if progress is not None:
            progress.finish()
        flush_timeout = 10.0 if (spawn or connect) else background.NO_TIMEOUT
        plot_kw = {"v_ref": v_ref, "title": sc.name}
        figures: list[Path] = []
        if bg is not None:
            figures, bg_warnings = bg.finish(
                R.arrays() if plots else None,
                tmp,
                plot_kw=plot_kw,
                flush_timeout=flush_timeout,
            )
            for w in bg_warnings:
                warnings.warn(RunWarning(w), stacklevel=2)
        elif rec is not None:
            # an unreachable viewer must not hang the run; the file is local
            try:
                rec.flush(timeout_sec=flush_timeout)
            except RuntimeError as e:
                warnings.warn(RunWarning(f"viewer: {e}"), stacklevel=2)
            rec.disconnect()
        m = {k: v[0] for k, v in result.metrics.items()}
        summary = {
            "scenario": sc.resolved,
            **summary_from_metrics(m),
            "diverged": bool(m["diverged"]),
            "warned": bool(m["warned"]),
            "error": m["error"] or None,
            "sim_duration_s": float(sc.config.duration),
            "wall_time_s": wall,
            "versions": versions(),
            "files": [],
        }
        files = ["summary.json"]
        if rerun:
            files.append("recording.rrd")
        if plots and bg is None:
            from khr3hv import plots as plots_mod

            figures = plots_mod.plot_run(R.arrays(), tmp, **plot_kw)
        files += [p.name for p in figures]
        summary["files"] = sorted(files)
        with open(tmp / "summary.json", "w") as f:
            json.dump(summary, f, indent=2)
            f.write("\n")
        if out.is_symlink() or out.exists():
            if not force:
                raise ScenarioError(f"output directory {str(out)!r} appeared meanwhile")
            # checked again: it may have changed while the episode ran
            check_replaceable(out)
            warnings.warn(
                RunNote(
                    f"--force: replacing the earlier run in {str(out)!r} "
                    f"({', '.join(sorted(p.name for p in out.iterdir()))})"
                ),
                stacklevel=2,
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
        if bg is not None:
            bg.close()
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
    One without an owner file (being created, or not ours) is left alone.
    Each one removed is a RunNote."""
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
            warnings.warn(
                RunNote(f"removed {d.name!r}, left by a killed run{pid}"), stacklevel=2
            )
        finally:
            os.close(fd)
    return removed
