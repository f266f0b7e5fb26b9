"""`khr3hv inspect RECORDING.rrd`: rebuild a run's summary from the logged
data alone (khr3hv.recording.read) and redraw plots."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from khr3hv.cli import error


def handle(args: argparse.Namespace) -> int:
    from khr3hv.recording import RecordingError, summarize
    from khr3hv.scenario import format_table

    try:
        if args.plots:
            from khr3hv.plots import FILES
            from khr3hv.scenario import ScenarioError, check_out_path

            try:
                check_out_path(Path(args.plots), "--plots")
            except ScenarioError as e:
                raise RecordingError(str(e)) from None
            pdir = Path(args.plots)
            if pdir.exists() and not pdir.is_dir():
                raise RecordingError(
                    f"--plots {str(pdir)!r} is a file, not a directory"
                )

            clash = [f for f in FILES if (pdir / f).exists()]
            if clash and not args.force:
                raise RecordingError(
                    f"--plots {str(pdir)!r} already holds {', '.join(clash)}: "
                    "pass another directory or --force"
                )
        s, a, scenario = summarize(args.recording)
    except RecordingError as e:
        return error("inspect", str(e))
    if args.json:
        print(json.dumps(s, indent=2))
    else:
        print(f"{args.recording}: {scenario.get('name', '?')}, {s['ticks']} ticks")
        d = s["step_durations_s"]
        durations = " ".join(f"{x:.3g}" for x in d) + " s" if d else "-"
        print(format_table(s, (("step durations", durations),)))
    if args.plots:
        from khr3hv.cli.files import cannot_write
        from khr3hv.episode import metric_v_ref
        from khr3hv.plots import plot_run

        v_ref = metric_v_ref(scenario.get("controller", {}))
        try:
            pdir.mkdir(parents=True, exist_ok=True)
            paths = plot_run(a, pdir, v_ref=v_ref, title=scenario.get("name", ""))
        except OSError as e:
            return cannot_write("inspect", f"--plots {str(pdir)!r}", e)
        for p in paths:
            print(f"  wrote {p}")
    return 0


HELP = "rebuild a run's summary from its recording.rrd"
DESCRIPTION = (
    "Read a khr3hv recording with Rerun's reader and recompute "
    "steps, step durations, transit delays and the fall from the logged data."
)


def register(p) -> None:
    """Add the command's arguments to its parser, p."""
    p.add_argument("recording", help="recording.rrd written by `khr3hv run`")
    p.add_argument("--plots", metavar="DIR", help="redraw the plots into DIR")
    p.add_argument("--force", action="store_true", help="overwrite plots in DIR")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
