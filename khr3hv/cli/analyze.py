"""`khr3hv analyze`: contact events, transit delays and step timing of a
sensor log, as the simulation measures them (docs/analyzer.md)."""

from __future__ import annotations

import json
import math
import numbers

from khr3hv.cli import error
from khr3hv.cli.files import check_input, check_new, write_all

HELP = "contact events, transit delays and step timing of a sensor log"
DESCRIPTION = (
    "Detect each foot's contacts in an analyzer CSV, a simulation "
    "trace (.npz from khr3hv.hardware.save_trace) or recording (.rrd), measure "
    "transit delays and step timing as the simulation summary does, and draw "
    "the Fig. 6f style plot."
)


def register(p) -> None:
    """Add the command's arguments to its parser, p."""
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


def handle(args) -> int:
    from khr3hv import hardware
    from khr3hv.config import sensor_params
    from khr3hv.sensor import DEFAULT_PRESET

    for opt, v in (("--v-ref", args.v_ref), ("--v-contact", args.v_contact)):
        # a voltage the ADC can read: its banner's reference is at most 50 V
        if v is not None and not (math.isfinite(v) and 0 < v <= 50):
            return error(
                "analyze", f"{opt} = {v!r} is out of range: must be in (0, 50] V"
            )
    try:
        check_new(args.plot, "plot file", image=True)
        check_new(args.json, "summary file")
        params = sensor_params(args.sensor or DEFAULT_PRESET, "--sensor")
        items = []
        for path in [args.log] + ([args.compare] if args.compare else []):
            check_input(path, "log", "sensor log CSV")
            log = hardware.load(path)
            an = hardware.analyze(
                log, v_contact=args.v_contact, v_ref=args.v_ref, params=params
            )
            items.append((log, an))
    except UnicodeDecodeError as e:
        return error("analyze", f"{path}: not UTF-8 text (byte {e.start})")
    except (OSError, ValueError) as e:
        return error("analyze", str(e))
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
        writers.append((args.plot, lambda: hardware.plot(items, args.plot)))
    failed = write_all(writers, "analyze")
    if failed is not None:
        return failed
    if args.plot:
        print(f"plot: {args.plot}")
    return 0
