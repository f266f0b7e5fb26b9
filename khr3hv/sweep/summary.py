"""A sweep's per-point summary: success rate, counts, and the mean and
standard deviation of each metric, as a table and as text."""

from __future__ import annotations

import math

import numpy as np

from khr3hv.sweep.plan import Plan
from khr3hv.sweep.store import param_type, param_value


def summarize(p: Plan, table):
    """One row per point: success rate (neither fell nor diverged), counts,
    and mean and std of distance, speed, step duration and transit delay
    (NaNs of episodes without steps left out)."""
    import pyarrow as pa

    d = table.to_pydict()
    pid = np.asarray(d["point_id"])
    rows: dict[str, list] = {"point_id": list(range(len(p.points)))}
    for n in p.params:
        kind = param_type([pt[n] for pt in p.points])
        rows[n] = [param_value(pt[n], kind) for pt in p.points]
    cols = {k: [] for k in _SUMMARY_STATS}
    for i in range(len(p.points)):
        sel = pid == i
        fell = np.asarray(d["fell"])[sel]
        div = np.asarray(d["diverged"])[sel]
        dist = np.asarray(d["distance_m"], float)[sel]
        cols["episodes"].append(int(sel.sum()))
        cols["success_rate"].append(float(np.mean(~fell & ~div)))
        cols["falls"].append(int(fell.sum()))
        cols["diverged"].append(int(div.sum()))
        cols["warned"].append(int(np.asarray(d["warned"])[sel].sum()))
        speed = dist / p.durations[i]
        for name, a in (
            ("distance", dist),
            ("speed", speed),
            ("step", np.asarray(d["mean_step_s"], float)[sel]),
            ("transit_delay", np.asarray(d["mean_transit_delay_s"], float)[sel]),
            ("land_speed", np.asarray(d["mean_land_speed_m_s"], float)[sel]),
        ):
            unit = {"distance": "m", "speed": "mps", "land_speed": "mps"}.get(name, "s")
            m, s = _mean_std(a)
            cols[f"{name}_mean_{unit}"].append(m)
            cols[f"{name}_std_{unit}"].append(s)
    rows.update(cols)
    return pa.table(rows)


def _mean_std(a: np.ndarray) -> tuple[float, float]:
    a = a[np.isfinite(a)]
    if not len(a):
        return math.nan, math.nan
    return float(a.mean()), float(a.std(ddof=1)) if len(a) > 1 else 0.0


def format_summary(summary, max_rows: int = 200) -> str:
    d = summary.to_pydict()
    params = [c for c in d if c not in _SUMMARY_FIXED]

    def pm(a, b, fmt):
        return "nan" if a is None or math.isnan(a) else f"{a:{fmt}}±{b:{fmt}}"

    head = [
        "point",
        *params,
        "n",
        "success",
        "distance_m",
        "speed_mps",
        "step_s",
        "delay_s",
        "div",
        "warn",
    ]
    lines = []
    for i in range(min(len(d["point_id"]), max_rows)):
        lines.append(
            [
                str(d["point_id"][i]),
                *[_fmt(d[c][i]) for c in params],
                str(d["episodes"][i]),
                f"{d['success_rate'][i]:.2f}",
                pm(d["distance_mean_m"][i], d["distance_std_m"][i], ".3f"),
                pm(d["speed_mean_mps"][i], d["speed_std_mps"][i], ".4f"),
                pm(d["step_mean_s"][i], d["step_std_s"][i], ".3f"),
                pm(d["transit_delay_mean_s"][i], d["transit_delay_std_s"][i], ".3f"),
                str(d["diverged"][i]),
                str(d["warned"][i]),
            ]
        )
    w = [max(len(r[j]) for r in [head, *lines]) for j in range(len(head))]
    text = "\n".join(
        "  ".join(c.rjust(w[j]) for j, c in enumerate(r)) for r in [head, *lines]
    )
    if len(d["point_id"]) > max_rows:
        text += f"\n... {len(d['point_id']) - max_rows} more points in summary.csv"
    return text


# per-point summary columns besides the swept parameters
_SUMMARY_STATS = (
    "episodes",
    "success_rate",
    "falls",
    "diverged",
    "warned",
    "distance_mean_m",
    "distance_std_m",
    "speed_mean_mps",
    "speed_std_mps",
    "step_mean_s",
    "step_std_s",
    "transit_delay_mean_s",
    "transit_delay_std_s",
    "land_speed_mean_mps",
    "land_speed_std_mps",
)
_SUMMARY_FIXED = {"point_id", *_SUMMARY_STATS}


def _fmt(v) -> str:
    return f"{v:.4g}" if isinstance(v, float) else str(v)
