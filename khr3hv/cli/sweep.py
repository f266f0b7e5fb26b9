"""`khr3hv sweep SPEC --out DIR`: the command line over khr3hv.sweep (plan,
execute, store, summary)."""

from __future__ import annotations

import signal
import sys
from pathlib import Path

from khr3hv.cli import error, printed
from khr3hv.cli.files import cannot_write
from khr3hv.interrupts import Interrupts

HELP = "run a grid/random sweep of episodes into Parquet (resumable)"
DESCRIPTION = (
    "Run the episodes of a sweep spec (docs/sweep.md) into DIR; "
    "rerunning the same command resumes a killed sweep."
)


def register(p) -> None:
    """Add the command's arguments to its parser, p."""
    p.add_argument("spec", help="sweep spec (.toml)")
    p.add_argument("--out", required=True, metavar="DIR", help="results directory")
    p.add_argument(
        "--threads",
        type=int,
        default=0,
        help="Batch threads (local: default all cores; ray: per task, default 1)",
    )
    p.add_argument("--backend", choices=("local", "ray"), default="local")
    p.add_argument(
        "--address",
        default=None,
        help="Ray cluster address (default: start a local instance)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def handle(args) -> int:
    # the exit code comes from the signal, wherever it landed (stop.signum)
    with Interrupts() as stop:
        try:
            code = _sweep(args)
        except BaseException:
            if stop.signum is None:
                raise
        if stop.signum is None:
            return code
        stop.shield()
        chunks = Path(args.out) / "chunks"
        kept = chunks.is_dir() and any(chunks.glob("chunk-*.parquet"))
        print(
            f"khr3hv sweep: interrupted ({signal.Signals(stop.signum).name}): "
            + (
                "finished chunks are kept in --out; run the same command again "
                "to resume"
                if kept
                else "no chunk had finished; nothing is kept"
            ),
            file=sys.stderr,
        )
        return stop.code


def _sweep(args) -> int:
    from khr3hv import sweep

    if args.threads < 0:
        return error(
            "sweep",
            f"--threads = {args.threads} is out of range: must be an integer >= 0 "
            "(0: all cores)",
        )
    if args.address and args.backend != "ray":
        return error("sweep", "--address needs --backend ray")
    try:
        sweep.check_out(Path(args.out))  # before a large spec is expanded
        p = sweep.load_spec(args.spec)
        text = Path(args.spec).read_text()
        with printed("sweep", {sweep.SweepWarning: "warning:"}):
            res = sweep.run_sweep(
                p,
                args.out,
                spec_text=text,
                threads=args.threads,
                backend=args.backend,
                address=args.address,
                progress=not args.quiet,
            )
    except sweep.SpecError as e:
        return error("sweep", str(e))
    except OSError as e:  # finished chunks stay in --out
        return cannot_write("sweep", f"--out {str(args.out)!r}", e)
    if not res["ran"]:
        print(
            f"khr3hv sweep: nothing left to run: all {len(p.episodes)} episodes "
            f"of this spec are already in {str(args.out)!r}; summary rebuilt "
            "from them",
            file=sys.stderr,
        )
    print(sweep.format_summary(res["summary"]))
    print(
        f"{len(p.episodes)} episodes ({res['ran']} run now), {len(p.points)} "
        f"points -> {args.out}"
    )
    return 0
