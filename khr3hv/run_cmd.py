"""`khr3hv run [SCENARIO.toml] [options]`: the command line over
khr3hv.scenario (resolve a scenario, execute it into a run directory)."""

from __future__ import annotations

import argparse
import signal
import sys
from pathlib import Path

from khr3hv.cli import cannot_write, error
from khr3hv.scenario import (
    URL_SCHEMES,
    Interrupts,
    Progress,
    Scenario,
    ScenarioError,
    check_out_path,
    check_replaceable,
    execute,
    format_table,
    load_toml,
    resolve,
)


def target_dir(args, name: str) -> Path:
    out = Path(args.out) if args.out else Path("runs") / name
    check_out_path(out, "--out" if args.out else "output directory")
    if out.is_symlink() or out.exists():
        if not args.force:
            raise ScenarioError(
                f"output directory {str(out)!r} exists: pass --out NEW_DIR, or "
                "--force to replace it (only an earlier run's output)"
            )
        check_replaceable(out)
    return out


def handle(args: argparse.Namespace) -> int:
    try:
        toml = load_toml(args.scenario) if args.scenario else None
        sc = resolve(
            toml,
            terrain=args.terrain,
            controller=args.controller,
            duration=args.duration,
            seed=args.seed,
            # named as typed, so an error names the option the user gave
            **{"v_ref" if args.v_ref_flag == "--v-ref" else "vref": args.vref},
            sensor=args.sensor,
            pads=args.pads,
            name=args.name,
        )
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
    prog = None if args.quiet else Progress(sc.config.duration)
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
    try:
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
    except ScenarioError as e:
        return error("run", str(e))
    except OSError as e:  # execute removed its temporary directory
        return cannot_write("run", f"the output {str(out)!r}", e)
    print(format_table(s))
    print(f"  wrote {out}/: {', '.join(s['files'])}")
    return 0


def _float(name):
    def conv(s):
        try:
            return float(s)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} = {s!r}: not a number") from None

    return conv


def _int(name):
    def conv(s):
        try:
            return int(s)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{name} = {s!r}: not an integer"
            ) from None

    return conv


class _Spelled(argparse.Action):
    """Store --v-ref's value, and which spelling was given."""

    def __call__(self, parser, namespace, values, option_string=None):
        setattr(namespace, self.dest, values)
        namespace.v_ref_flag = option_string


def register(sub) -> None:
    p = sub.add_parser(
        "run",
        help="run a scenario: Rerun recording, summary.json and plots",
        description="Run one episode (default: smooth-hard, table2, 10 s, seed 0) "
        "and write runs/<terrain>-<controller>-s<seed>/ (recording.rrd, "
        "summary.json, plots). Options override the scenario TOML.",
    )
    p.add_argument("scenario", nargs="?", help="scenario TOML file")
    p.add_argument("--terrain", help="terrain preset name or terrain .toml file")
    p.add_argument("--controller", help="controller name (table2, open-loop)")
    p.add_argument("--duration", type=_float("--duration"), help="seconds (0, 3600]")
    p.add_argument("--seed", type=_int("--seed"), help="episode seed (>= 0)")
    p.add_argument(
        "--v-ref",
        "--vref",  # the old spelling
        dest="vref",
        type=_float("--v-ref"),
        action=_Spelled,
        help="table2 threshold V_REF [V] (also --vref)",
    )
    p.add_argument("--sensor", help="sensor preset")
    p.add_argument("--pads", help="foot pads: single or quad")
    p.add_argument("--name", help="run name (default <terrain>-<controller>-s<seed>)")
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
    p.set_defaults(func=handle, v_ref_flag=None)
