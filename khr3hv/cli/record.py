"""`khr3hv record`: the Arduino analyzer's serial stream into a new CSV
(docs/analyzer.md)."""

from __future__ import annotations

import math
import sys

from khr3hv.cli import error
from khr3hv.cli.files import check_new
from khr3hv.fields import did_you_mean

HELP = "record the Arduino analyzer's serial stream to a new CSV"
DESCRIPTION = (
    "Read firmware/analyzer's CSV stream from a serial port into "
    "a new file (flushed per line, never overwritten). Malformed lines are "
    "counted and skipped; a vanished port ends the recording, keeping the data."
)


def register(p) -> None:
    """Add the command's arguments to its parser, p."""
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


def _rerun_sink(target: str):
    import rerun as rr

    from khr3hv.recording import entities as E

    rec = rr.RecordingStream("khr3hv_record")
    if target == "spawn":
        rec.spawn()
    elif target == "connect":
        rec.connect_grpc()
    elif target.endswith(".rrd"):
        check_new(target, "Rerun file")
        rec.save(target)
    else:
        hint = did_you_mean(target, ("spawn", "connect"))
        raise ValueError(
            f"--rerun = {target!r} is out of range{hint}: must be 'spawn', "
            "'connect' or FILE.rrd"
        )

    def on_row(t: float, vl: float, vr: float) -> None:
        rec.set_time(E.LIVE_TIMELINE, duration=t)
        rec.log(E.LIVE_VOLTS[0], rr.Scalars(vl))
        rec.log(E.LIVE_VOLTS[1], rr.Scalars(vr))

    return rec, on_row


def handle(args) -> int:
    from khr3hv import hardware

    if args.duration is not None and not (
        math.isfinite(args.duration) and args.duration > 0
    ):
        return error(
            "record",
            f"--duration = {args.duration} is out of range: must be in (0, inf) s",
        )
    try:
        check_new(args.out, "output file")
        rec, on_row = _rerun_sink(args.rerun) if args.rerun else (None, None)
        print(
            f"recording {args.port} at {args.baud} baud into {args.out} "
            "(Ctrl-C to stop)",
            file=sys.stderr,
        )
        stats = hardware.RecordStats()
        try:
            hardware.record(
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
        stats.rows = hardware.count_rows(args.out)
    except (OSError, ValueError) as e:
        return error("record", str(e))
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
