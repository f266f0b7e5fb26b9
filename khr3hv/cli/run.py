"""`khr3hv run [SCENARIO.toml] [options]`: the command line over
khr3hv.scenario (resolve a scenario, execute it into a run directory)."""

from __future__ import annotations

import argparse
import signal
import sys
from pathlib import Path

from khr3hv.cli import error, printed
from khr3hv.cli.files import cannot_write
from khr3hv.interrupts import Interrupts
from khr3hv.progress import run_progress
from khr3hv.scenario import (
    URL_SCHEMES,
    RunNote,
    RunWarning,
    Scenario,
    ScenarioError,
    check_out_path,
    check_replaceable,
    execute,
    format_table,
    load_toml,
    options,
    resolve,
)


def target_dir(args, name: str) -> Path:
    out = Path(args.out) if args.out else Path("runs") / name
    check_out_path(out, "--out" if args.out else "output directory")
    if out.is_symlink() or out.exists():
        if not args.force:
            link = " (a symbolic link)" if out.is_symlink() else ""
            raise ScenarioError(
                f"output directory {str(out)!r}{link} exists: pass --out NEW_DIR, "
                "or --force to replace it (only an earlier run's output)"
            )
        check_replaceable(out)
    return out


def handle(args: argparse.Namespace) -> int:
    try:
        toml = load_toml(args.scenario) if args.scenario else None
        values = {k: getattr(args, k) for k in options()}
        sc = resolve(toml, **values)
        if args.no_rerun and (args.spawn or args.connect):
            raise ScenarioError("--no-rerun conflicts with --spawn / --connect")
        if args.connect and not args.connect.startswith(URL_SCHEMES):
            raise ScenarioError(
                f"--connect {args.connect!r}: must start with one of "
                f"{', '.join(URL_SCHEMES)} (e.g. rerun+http://127.0.0.1:9876/proxy)"
            )
        out = target_dir(args, sc.name)
    except ScenarioError as e:
        return error("run", str(e))
    print(
        f"khr3hv run {sc.name}: {sc.resolved['terrain']['label']}, "
        f"{sc.config.controller}, {sc.config.duration:g} s, seed {sc.seed} -> {out}",
        file=sys.stderr,
    )
    prog = None if args.quiet else run_progress(sc.config.duration)
    # SIGINT and SIGTERM unwind, so execute removes its temporary directory
    with Interrupts() as stop:
        try:
            code = _execute(args, sc, out, prog)
        except BaseException:
            if stop.signum is None:
                raise
            code = None
        if stop.signum is not None:
            stop.shield()
            name = signal.Signals(stop.signum).name
            if code == 0:  # swallowed until the output was in place
                done = f"{str(out)!r} was written before it stopped"
            else:
                done = "its temporary files were removed"
            print(f"khr3hv run: interrupted ({name}); {done}", file=sys.stderr)
            return stop.code
    return code


def _execute(args, sc: Scenario, out: Path, prog) -> int:
    from khr3hv.background import OutputError

    try:
        with printed("run", {RunWarning: "warning:", RunNote: ""}):
            s = execute(
                sc,
                out,
                rerun=not args.no_rerun,
                spawn=args.spawn,
                connect=args.connect,
                plots=not args.no_plots,
                force=args.force,
                progress=prog,
            )
    except (ScenarioError, OutputError) as e:
        return error("run", str(e))
    except OSError as e:  # execute removed its temporary directory
        return cannot_write("run", f"the output {str(out)!r}", e)
    print(format_table(s))
    print(f"  wrote {out}/: {', '.join(s['files'])}")
    if s.get("error"):  # the run stopped there; what it did is written
        error("run", f"{s['error']}; the simulation stopped there")
        return 1
    return 0


def _typed(kind: type, flag: str):
    if kind is str:
        return str
    words = "an integer" if kind is int else "a number"

    def conv(s):
        try:
            return kind(s)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{flag} = {s!r}: not {words}") from None

    return conv


HELP = "run a scenario: Rerun recording, summary.json and plots"
DESCRIPTION = (
    "Run one episode (default: smooth-hard, table2, 10 s, seed 0) "
    "and write runs/<terrain>-<controller>[-imu]-s<seed>/ (recording.rrd, "
    "summary.json, plots). Options override the scenario TOML."
)


def register(p) -> None:
    """Add the command's arguments to its parser, p."""
    p.add_argument("scenario", nargs="?", help="scenario TOML file")
    # one option per scenario field it sets (khr3hv.scenario.options)
    for key, o in options().items():
        if o.kind is bool:
            p.add_argument(
                o.flag, dest=key, action=argparse.BooleanOptionalAction, help=o.help
            )
        else:
            p.add_argument(o.flag, dest=key, type=_typed(o.kind, o.flag), help=o.help)
    p.add_argument("--out", help="output directory (default runs/<name>)")
    p.add_argument(
        "--force",
        action="store_true",
        help="replace an earlier run's output directory (nothing else)",
    )
    p.add_argument("--spawn", action="store_true", help="open the Rerun viewer")
    p.add_argument(
        "--connect",
        metavar="URL",
        help="stream to a running viewer, e.g. rerun+http://127.0.0.1:9876/proxy",
    )
    p.add_argument("--no-rerun", action="store_true", help="no Rerun recording")
    p.add_argument("--no-plots", action="store_true", help="no plot images")
    p.add_argument("--quiet", action="store_true", help="no progress output")
