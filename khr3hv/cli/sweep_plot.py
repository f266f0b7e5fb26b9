"""`khr3hv sweep-plot DIR`: heatmaps of a finished sweep's summary
(khr3hv.sweep_plot)."""

from __future__ import annotations

from khr3hv.cli import error
from khr3hv.cli.files import cannot_write

HELP = "heatmaps of a sweep's summary (success rate, speed, ...)"
DESCRIPTION = "Draw heatmaps of DIR/summary.parquet into DIR/plots."


def register(q) -> None:
    """Add the command's arguments to its parser, q."""
    q.add_argument("dir", metavar="DIR")
    q.add_argument("--x", default=None, help="swept field on the x axis")
    q.add_argument("--y", default=None, help="swept field on the y axis")
    q.add_argument(
        "--metrics",
        default="success_rate,speed_mean_mps",
        help="comma-separated summary columns",
    )
    q.add_argument(
        "--force", action="store_true", help="replace existing plots in DIR/plots"
    )


def handle(args) -> int:
    from khr3hv import sweep
    from khr3hv.sweep_plot import plot

    metrics = [m.strip() for m in args.metrics.split(",") if m.strip()]
    if not metrics:
        return error(
            "sweep-plot", f"--metrics {args.metrics!r}: name at least one column"
        )
    if args.x is not None and args.x == args.y:
        return error(
            "sweep-plot", f"--x and --y are both {args.x!r}: name two swept fields"
        )
    try:
        files = plot(
            args.dir,
            x=args.x,
            y=args.y,
            metrics=metrics,
            force=args.force,
        )
    except (sweep.SpecError, FileNotFoundError) as e:
        return error("sweep-plot", str(e))
    except OSError as e:
        return cannot_write("sweep-plot", f"{args.dir!r}/plots", e)
    for f in files:
        print(f)
    return 0
