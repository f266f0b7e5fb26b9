"""`khr3hv record`, `khr3hv analyze`, `khr3hv fit`: the pressure-sensor
analyzer bridge (docs/analyzer.md)."""

from __future__ import annotations

import json
import math
import numbers
import os
import sys
from pathlib import Path

from khr3hv.cli import did_you_mean, error


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "record",
        help="record the Arduino analyzer's serial stream to a new CSV",
        description="Read firmware/analyzer's CSV stream from a serial port into "
        "a new file (flushed per line, never overwritten). Malformed lines are "
        "counted and skipped; a vanished port ends the recording, keeping the data.",
    )
    p.add_argument("--port", required=True, help="serial port, e.g. /dev/ttyACM0")
    p.add_argument("--baud", type=int, default=115200, help="default 115200")
    p.add_argument("--out", required=True, help="new CSV file to write")
    p.add_argument("--duration", type=float, help="stop after this many seconds")
    p.add_argument(
        "--rerun",
        metavar="TARGET",
        help="stream V_L, V_R live into Rerun: 'spawn' (open a viewer), "
        "'connect' (a running viewer) or a new FILE.rrd",
    )
    p.set_defaults(func=_record)

    p = subparsers.add_parser(
        "analyze",
        help="contact events, transit delays and step timing of a sensor log",
        description="Detect each foot's contacts in an analyzer CSV, a simulation "
        "trace (.npz from khr3hv.analyzer.save_trace) or recording (.rrd), measure "
        "transit delays and step timing as the simulation summary does, and draw "
        "the Fig. 6f style plot.",
    )
    p.add_argument("log", help="FILE.csv, FILE.npz or FILE.rrd")
    p.add_argument("--compare", metavar="LOG", help="a second log (e.g. simulated)")
    p.add_argument("--sensor", default=None, help="sensor preset name or .toml")
    p.add_argument("--v-ref", type=float, help="V_REF [V] (default: table2's)")
    p.add_argument(
        "--v-contact",
        type=float,
        help="contact threshold [V] (default: the "
        "sensor model's V_out at the simulation's contact force)",
    )
    p.add_argument("--plot", metavar="PNG", help="write the plot here (new file)")
    p.add_argument("--json", metavar="FILE", help="write the summary here (new file)")
    p.set_defaults(func=_analyze)

    p = subparsers.add_parser(
        "fit",
        help="fit the sensor model to force/voltage data, write a preset",
        description="Least-squares fit of the sensor model. force_n,v_out (static "
        "table) fits r0, pi, kn; t_s,force_n,v_out (time series) also ms, bs. ks, "
        "geometry and circuit stay fixed (not identifiable from V_out alone).",
    )
    p.add_argument("data", help="CSV: force_n,v_out or t_s,force_n,v_out")
    p.add_argument("--sensor", default=None, help="base preset name or .toml")
    p.add_argument("--free", help="comma-separated fields to fit (default by data)")
    p.add_argument("--out", metavar="TOML", help="write the fitted preset (new file)")
    p.add_argument("--plot", metavar="PNG", help="data against model (new file)")
    p.add_argument("--json", metavar="FILE", help="write the results (new file)")
    p.set_defaults(func=_fit)


def _err(msg: str, cmd: str) -> int:
    return error(cmd, msg)


def _input(path: str, what: str, expected: str) -> None:
    """Refuse, with one short line, an input that is a directory or a binary
    file where a CSV is read (its header would be printed as garbage)."""
    p = Path(path)
    if p.is_dir():
        raise ValueError(f"{what} {path!r} is a directory: pass a {expected} file")
    if p.suffix.lower() != ".csv" and expected != "force/voltage CSV":
        return  # .npz, .rrd: their readers say what is wrong
    try:
        with open(p, "rb") as f:
            head = f.read(4096)
    except OSError:
        return  # the reader reports it
    bad = [head.find(b"\0")]
    try:
        head.decode("utf-8")
    except UnicodeDecodeError as e:
        if e.start < len(head) - 3:  # not a character cut by the 4096 bytes
            bad.append(e.start)
    bad = min((b for b in bad if b >= 0), default=-1)
    if bad >= 0:
        hint = (
            "; a recording is read with `khr3hv inspect`" if head[:3] == b"RRF" else ""
        )
        raise ValueError(
            f"{what} {path!r} is not a text file (byte {bad}): expected a "
            f"{expected}{hint}"
        )


def _new(path: str | None, what: str, image: bool = False) -> None:
    """Refuse, before anything is written, an output file that exists or
    cannot be created (and for a plot, a suffix matplotlib cannot write)."""
    if not path:
        return
    if "\0" in path:
        raise ValueError(f"{what} {path!r}: a path must not contain a NUL byte")
    p = Path(path)
    if image:
        from matplotlib.backends.backend_agg import FigureCanvasAgg

        kinds = sorted(FigureCanvasAgg.get_supported_filetypes())
        ext = p.suffix.lower().lstrip(".")
        if ext and ext not in kinds:
            raise ValueError(
                f"{what} {path!r}: unknown image type {p.suffix!r}; allowed "
                f"suffixes: {', '.join('.' + k for k in kinds)}"
            )
    try:
        if p.exists() or p.is_symlink():
            raise FileExistsError(f"{what} {path!r} already exists; choose a new name")
        parent = p.parent
        if not parent.is_dir():
            why = "is a file" if parent.exists() else "does not exist"
            raise ValueError(f"{what} {path!r}: directory {str(parent)!r} {why}")
        if not os.access(parent, os.W_OK | os.X_OK):
            raise ValueError(
                f"{what} {path!r}: directory {str(parent)!r} is not writable"
            )
    except OSError as e:
        if isinstance(e, FileExistsError):
            raise
        raise ValueError(f"{what} {path!r}: {e.strerror}") from None


def _write_all(writers, cmd: str) -> int | None:
    """Run (path, write) in order; on an OSError (or Ctrl-C, re-raised)
    remove the files written so far (all new: _new checked) and return the
    error's exit status."""
    done = []
    try:
        for path, write in writers:
            write()
            done.append(path)
    except BaseException as e:
        if not isinstance(e, FileExistsError):
            done.append(path)  # possibly created, empty or partial, by write
        for d in done:
            Path(d).unlink(missing_ok=True)
        if not isinstance(e, OSError):
            raise
        where = e.filename or path
        return _err(f"cannot write {where!r}: {e.strerror or e}; nothing written", cmd)
    return None


def sensor_params(spec: str | None):
    """--sensor: a preset name or a sensor .toml file (khr3hv.config's
    resolver, as a scenario's [sensor] preset); None: the default preset."""
    from khr3hv.config import sensor_params as resolve
    from khr3hv.sensor import DEFAULT_PRESET

    return resolve(DEFAULT_PRESET if spec is None else spec, "--sensor")


def _rerun_sink(target: str):
    import rerun as rr

    rec = rr.RecordingStream("khr3hv_record")
    if target == "spawn":
        rec.spawn()
    elif target == "connect":
        rec.connect_grpc()
    elif target.endswith(".rrd"):
        _new(target, "Rerun file")
        rec.save(target)
    else:
        hint = did_you_mean(target, ("spawn", "connect"))
        raise ValueError(
            f"--rerun {target!r}{hint}: allowed 'spawn', 'connect', FILE.rrd"
        )

    def on_row(t: float, vl: float, vr: float) -> None:
        rec.set_time("time", duration=t)
        rec.log("analyzer/V_L", rr.Scalars(vl))
        rec.log("analyzer/V_R", rr.Scalars(vr))

    return rec, on_row


def _record(args) -> int:
    from khr3hv import analyzer

    if args.duration is not None and not (
        math.isfinite(args.duration) and args.duration > 0
    ):
        return _err(f"--duration = {args.duration}: must be > 0 s", "record")
    try:
        _new(args.out, "output file")
        rec, on_row = _rerun_sink(args.rerun) if args.rerun else (None, None)
        print(
            f"recording {args.port} at {args.baud} baud into {args.out} "
            "(Ctrl-C to stop)",
            file=sys.stderr,
        )
        stats = analyzer.RecordStats()
        try:
            analyzer.record(
                args.port,
                args.out,
                baud=args.baud,
                duration=args.duration,
                on_row=on_row,
                stats=stats,
            )
        except KeyboardInterrupt:
            stats.error = None
            print("stopped", file=sys.stderr)
        finally:
            if rec is not None:
                rec.flush()
        # the file is the truth: an interrupt can fall between a row's write
        # and its count
        stats.rows = analyzer.count_rows(args.out)
    except (OSError, ValueError) as e:
        return _err(str(e), "record")
    print(
        f"{stats.rows} rows written to {args.out}; {stats.malformed} malformed "
        "lines skipped",
        file=sys.stderr,
    )
    for ex in stats.examples:
        print(f"  malformed: {ex!r}", file=sys.stderr)
    if stats.disconnected:
        print(
            f"khr3hv record: error: {stats.error}; the {stats.rows} rows so far "
            "are kept",
            file=sys.stderr,
        )
        return 1
    return 0


def _analyze(args) -> int:
    from khr3hv import analyzer

    for opt, v in (("--v-ref", args.v_ref), ("--v-contact", args.v_contact)):
        # a voltage the ADC can read: its banner's reference is at most 50 V
        if v is not None and not (math.isfinite(v) and 0 < v <= 50):
            return _err(
                f"{opt} = {v!r} is out of range: must be in (0, 50] V", "analyze"
            )
    try:
        _new(args.plot, "plot file", image=True)
        _new(args.json, "summary file")
        params = sensor_params(args.sensor)
        items = []
        for path in [args.log] + ([args.compare] if args.compare else []):
            _input(path, "log", "sensor log CSV")
            log = analyzer.load(path)
            an = analyzer.analyze(
                log, v_contact=args.v_contact, v_ref=args.v_ref, params=params
            )
            items.append((log, an))
    except UnicodeDecodeError as e:
        return _err(f"{path}: not UTF-8 text (byte {e.start})", "analyze")
    except (OSError, ValueError) as e:
        return _err(str(e), "analyze")
    out = {}
    for log, an in items:
        s = an.summary()
        out[log.label] = s
        print(
            f"{log.label}: {len(log.t)} samples over {log.t[-1]:.2f} s; "
            f"v_contact {an.v_contact.round(4).tolist()} V, v_ref {an.v_ref} V"
        )
        for k, v in s.items():
            print(f"  {k:28s} {v:.4g}" if isinstance(v, float) else f"  {k:28s} {v}")
        if "metrics" in log.meta:
            m = log.meta["metrics"]
            print(
                f"  (simulation summary: steps {m.get('steps')}, mean_step_s "
                f"{m.get('mean_step_s'):.4g}, mean_transit_delay_s "
                f"{m.get('mean_transit_delay_s'):.4g})"
            )

    def finite(v):
        # JSON has no NaN: a metric with no value (no step, no delay) is null
        if isinstance(v, dict):
            return {k: finite(x) for k, x in v.items()}
        if isinstance(v, list | tuple):
            return [finite(x) for x in v]
        if isinstance(v, numbers.Real) and not isinstance(v, numbers.Integral):
            return float(v) if math.isfinite(v) else None
        return v

    def write_json():
        with open(args.json, "x") as f:
            json.dump(finite(out), f, indent=1, default=float, allow_nan=False)

    writers = []
    if args.json:
        writers.append((args.json, write_json))
    if args.plot:
        writers.append((args.plot, lambda: analyzer.plot(items, args.plot)))
    failed = _write_all(writers, "analyze")
    if failed is not None:
        return failed
    if args.plot:
        print(f"plot: {args.plot}")
    return 0


def _fit(args) -> int:
    from khr3hv import fit

    try:
        _new(args.out, "preset file")
        _new(args.plot, "plot file", image=True)
        _new(args.json, "json file")
        base = sensor_params(args.sensor)
        _input(args.data, "data", "force/voltage CSV")
        data = fit.load_data(args.data)
        free = tuple(s.strip() for s in args.free.split(",")) if args.free else None
        for k in free or ():
            if k not in fit.BOUNDS:
                raise ValueError(
                    f"--free field {k!r} is unknown{did_you_mean(k, fit.BOUNDS)}; "
                    f"allowed: {', '.join(sorted(fit.BOUNDS))}"
                )
        res = fit.fit(data, base, free)
    except UnicodeDecodeError as e:
        return _err(f"{args.data}: not UTF-8 text (byte {e.start})", "fit")
    except (OSError, ValueError) as e:
        return _err(str(e), "fit")
    print(res.report())
    bad = res.not_finite()
    if bad:
        # an undetermined fit: writing it would pass +-inf on as a preset
        return _err(
            f"the fit is not determined ({bad}); nothing written: give data "
            "that constrains every free field, or fewer --free fields",
            "fit",
        )
    comments = [
        f"khr3hv fit of {Path(args.data).name} ({res.kind}): "
        + ", ".join(
            f"{k} = {res.values[k]:.5g} +- {res.stderr[k]:.2g}" for k in res.free
        ),
        f"residual rms {res.rms * 1e3:.3f} mV; ks, geometry, circuit fixed",
    ]

    def write_json():
        with open(args.json, "x") as f:
            json.dump(
                {
                    "kind": res.kind,
                    "values": res.values,
                    "stderr": res.stderr,
                    "rms_v": res.rms,
                    "condition": res.condition,
                    "n": res.n,
                },
                f,
                indent=1,
            )

    writers = []
    if args.out:
        writers.append(
            (args.out, lambda: fit.write_sensor_toml(res.params, args.out, comments))
        )
    if args.plot:
        writers.append((args.plot, lambda: fit.plot(res, data, args.plot)))
    if args.json:
        writers.append((args.json, write_json))
    failed = _write_all(writers, "fit")
    if failed is not None:
        return failed
    if args.out:
        print(f"preset: {args.out}")
    if args.plot:
        print(f"plot: {args.plot}")
    return 0
