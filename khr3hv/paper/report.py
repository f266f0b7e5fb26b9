"""The whole reproduction into one directory, and report.md: each claim of
the paper beside the value measured here."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from khr3hv.paper.figures import fig3, fig4, fig5, fig6f, fig_roughness
from khr3hv.paper.runs import (
    ADC_NOISE,
    BALANCES,
    CONTROLLERS,
    PRESETS,
    Runner,
    Size,
    combinations,
    ground_runs,
    half_rate,
    roughness,
)


def _speed(m, duration):
    return m["distance_m"] / duration


def ground_table(runs: dict, size: Size) -> list[str]:
    rows = [
        "| ground | balance | falls | speed min / mean [m/s] | mean step [s] | "
        "transit delay [s] |",
        "|---|---|---|---|---|---|",
    ]
    for bal in BALANCES:
        for name in PRESETS:
            m = runs[name, bal].metrics
            v = _speed(m, size.duration)
            rows.append(
                f"| {name} | {bal} | {int(m['fell'].sum())}/{size.seeds} | "
                f"{v.min():.3f} / {v.mean():.3f} | "
                f"{np.nanmean(m['mean_step_s']):.3f} | "
                f"{np.nanmean(m['mean_transit_delay_s']):.3f} |"
            )
    return rows


def report(r: dict, size: Size, label: str, command: str, wall_s: float) -> str:
    """The Markdown report of the claims beside what was measured."""
    runs, f4, f6 = r["runs"], r["fig4"], r["fig6f"]
    step = {
        n: float(np.nanmean(runs[n, "none"].metrics["mean_step_s"])) for n in PRESETS
    }
    fastest = min(step, key=step.get)
    taus = {n: f4[n].get("tau_n_s", math.nan) for n in PRESETS}
    falls = {
        (n, b): int(runs[n, b].metrics["fell"].sum()) for n in PRESETS for b in BALANCES
    }
    amps, rate = list(size.amplitudes), r["roughness"]
    half = {k: half_rate(amps, v) for k, v in rate.items()}

    def mm(x):
        return f"> {amps[-1]:g}" if math.isinf(x) else f"{x:.2f}"

    def ms(x):
        return "-" if not math.isfinite(x) else f"{1e3 * x:.0f} ms"

    delay_log = f6["log"]["mean_transit_delay_s"]
    delay_sim = f6["sim"]["mean_transit_delay_s"]
    ratio = (
        half["table2", "imu"] / half["table2", "none"]
        if half["table2", "none"]
        else math.nan
    )
    claims = [
        (
            "eqs. (1)-(3): the film's V_out follows the closed form",
            "-",
            f"max error {r['fig3']['max_error_v']:.1e} V over 0-20 N",
            "fig3_sensor.png",
        ),
        (
            "force responses differ on the four grounds (Fig. 4)",
            "qualitative",
            "tau_n "
            + ", ".join(f"{n} {ms(taus[n])}" for n in PRESETS)
            + "; impact "
            + ", ".join(f"{f4[n].get('impact_n', math.nan):.1f} N" for n in PRESETS)
            + "; half the weight carried after "
            + ", ".join(f"{ms(f4[n].get('half_weight_s', math.nan))}" for n in PRESETS),
            "fig4_grounds.png",
        ),
        (
            "left and right legs alternate over time, with delays on "
            "non-smooth or soft ground (Fig. 5)",
            "qualitative",
            ", ".join(f"{n} {r['fig5'][n]['steps']} steps" for n in PRESETS)
            + f" in {size.duration:g} s (seed 0)",
            "fig5_legs.png",
        ),
        (
            "a leg movement takes least time on smooth-hard ground",
            "smooth-hard fastest",
            "mean step "
            + ", ".join(f"{n} {step[n]:.3f} s" for n in PRESETS)
            + f": fastest {fastest}"
            + (" (reproduced)" if fastest == "smooth-hard" else " (NOT reproduced)"),
            "-",
        ),
        (
            "the transit delay of the real robot agrees with the simulation (Fig. 6f)",
            "agreement",
            f"analyzer on a synthetic log {ms(delay_log)}, on a simulated run "
            f"{ms(delay_sim)} (no real log here: `khr3hv analyze REAL.csv "
            "--compare` makes this comparison on hardware)",
            "fig6f_analyzer.png",
        ),
        (
            "the robot walks non-smooth ground with Table II",
            "walks",
            ", ".join(f"{n} {falls[n, 'none']}/{size.seeds} falls" for n in PRESETS[2:])
            + "; with the IMU balance layer "
            + ", ".join(f"{falls[n, 'imu']}/{size.seeds}" for n in PRESETS[2:]),
            "-",
        ),
        (
            "(this project) the balance layer doubles the roughness table2 tolerates",
            "-",
            f"50 % falls at {mm(half['table2', 'none'])} mm alone, "
            f"{mm(half['table2', 'imu'])} mm with the layer "
            f"({ratio:.1f}x)"
            if math.isfinite(ratio)
            else "(more than the heights tried)",
            "fig_roughness.png",
        ),
    ]
    lines = [
        f"# The paper's claims, measured ({label} size)",
        "",
        f"Made by `{command}` in {wall_s / 60:.1f} min. Episodes: {size.seeds} "
        f"seeds (0..{size.seeds - 1}) of {size.duration:g} s per ground and "
        f"balance; ADC noise {ADC_NOISE * 1e3:g} mV. table2 with balance "
        "`none` is the paper's algorithm (two foot voltages, nothing else).",
        "",
        "| claim | paper | measured | figure |",
        "|---|---|---|---|",
        *[f"| {c} | {p} | {m} | {f} |" for c, p, m, f in claims],
        "",
        "## The four grounds (table2)",
        "",
        *ground_table(runs, size),
        "",
        "## Fall rate against RMS height (non-smooth-hard height field)",
        "",
        f"{size.rough_seeds} seeds a point, {size.rough_duration:g} s.",
        "",
        "| controller | balance | "
        + " | ".join(f"{a:g} mm" for a in amps)
        + " | 50 % falls at [mm] |",
        "|---|---|" + "---|" * len(amps) + "---|",
        *[
            f"| {c} | {b} | "
            + " | ".join(f"{100 * x:.0f} %" for x in v)
            + f" | {mm(half[c, b])} |"
            for (c, b), v in rate.items()
        ],
        "",
        "## Fig. 4: touchdowns on the four grounds",
        "",
        "| ground | touchdowns | mean tau_n | median impact force [N] | "
        "half the weight carried after |",
        "|---|---|---|---|---|",
        *[
            f"| {n} | {f4[n]['touchdowns']} | {ms(f4[n].get('tau_n_s', math.nan))} | "
            f"{f4[n].get('impact_n', math.nan):.1f} | "
            f"{ms(f4[n].get('half_weight_s', math.nan))} |"
            for n in PRESETS
        ],
        "",
    ]
    return "\n".join(lines)


FIGURES = (
    "fig3_sensor.png",
    "fig4_grounds.png",
    "fig5_legs.png",
    "fig6f_analyzer.png",
    "fig_roughness.png",
)


def reproduce(
    out_dir: Path,
    size: Size,
    *,
    nthread: int = 0,
    progress=None,
    stage: Callable[[str], None] | None = None,
    controllers: Sequence[str] = CONTROLLERS,
) -> dict:
    """Everything into out_dir (which must exist and be empty): the figures,
    the synthetic analyzer log, report.md. Returns the measured values.
    `controllers` are compared in the fall rate against roughness."""
    out_dir = Path(out_dir)
    runner = Runner(size.seconds_with(controllers), nthread, progress)
    say = stage or (lambda s: None)
    r: dict = {}
    say("Fig. 3: the sensor against its closed form")
    r["fig3"] = fig3(out_dir / FIGURES[0], size.static_points)
    say(
        f"the four grounds: table2 with and without the balance layer, "
        f"{size.seeds} seeds"
    )
    r["runs"] = ground_runs(runner, size)
    r["fig4"] = fig4(out_dir / FIGURES[1], r["runs"])
    r["fig5"] = fig5(out_dir / FIGURES[2], r["runs"])
    say("Fig. 6(f): the analyzer on a log and on a simulated run")
    r["fig6f"] = fig6f(out_dir / FIGURES[3], out_dir, runner)
    combos = len(combinations(controllers))
    say(f"fall rate against RMS height: {len(size.amplitudes)} heights x {combos}")
    r["roughness"] = roughness(runner, size, controllers=controllers)
    fig_roughness(
        out_dir / FIGURES[4],
        list(size.amplitudes),
        r["roughness"],
        size.rough_seeds,
        size.rough_duration,
    )
    return r
