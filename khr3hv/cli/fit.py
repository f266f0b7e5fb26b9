"""`khr3hv fit`: fit the sensor model to force/voltage data and write a
sensor preset (docs/analyzer.md)."""

from __future__ import annotations

import json
from pathlib import Path

from khr3hv.cli import error
from khr3hv.cli.files import check_input, check_new, write_all
from khr3hv.fields import did_you_mean

HELP = "fit the sensor model to force/voltage data, write a preset"
DESCRIPTION = (
    "Least-squares fit of the sensor model. force_n,v_out (static "
    "table) fits r0, pi, kn; t_s,force_n,v_out (time series) also ms, bs. ks, "
    "geometry and circuit stay fixed (not identifiable from V_out alone)."
)


def register(p) -> None:
    """Add the command's arguments to its parser, p."""
    p.add_argument("data", help="CSV: force_n,v_out or t_s,force_n,v_out")
    p.add_argument("--sensor", default=None, help="base preset name or .toml")
    p.add_argument("--free", help="comma-separated fields to fit (default by data)")
    p.add_argument("--out", metavar="TOML", help="write the fitted preset (new file)")
    p.add_argument("--plot", metavar="PNG", help="data against model (new file)")
    p.add_argument("--json", metavar="FILE", help="write the results (new file)")


def handle(args) -> int:
    from khr3hv.config import sensor_params
    from khr3hv.hardware import fit
    from khr3hv.sensor import DEFAULT_PRESET

    try:
        check_new(args.out, "preset file")
        check_new(args.plot, "plot file", image=True)
        check_new(args.json, "json file")
        base = sensor_params(args.sensor or DEFAULT_PRESET, "--sensor")
        check_input(args.data, "data", "force/voltage CSV")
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
        return error("fit", f"{args.data}: not UTF-8 text (byte {e.start})")
    except (OSError, ValueError) as e:
        return error("fit", str(e))
    print(res.report())
    bad = res.not_finite()
    if bad:
        # an undetermined fit: writing it would pass +-inf on as a preset
        return error(
            "fit",
            f"the fit is not determined ({bad}); nothing written: give data "
            "that constrains every free field, or fewer --free fields",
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
    failed = write_all(writers, "fit")
    if failed is not None:
        return failed
    if args.out:
        print(f"preset: {args.out}")
    if args.plot:
        print(f"plot: {args.plot}")
    return 0
