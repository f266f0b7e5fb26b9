"""Heatmaps of a sweep's per-point summary (khr3hv sweep-plot DIR)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from khr3hv.config import axis_label
from khr3hv.fields import did_you_mean
from khr3hv.sweep import MANIFEST, SUMMARY_FILES, SpecError, atomic_write

LABELS = {
    "success_rate": "success rate",
    "speed_mean_mps": "mean speed [m/s]",
    "distance_mean_m": "mean distance [m]",
    "step_mean_s": "mean step duration [s]",
    "transit_delay_mean_s": "mean transit delay [s]",
    "land_speed_mean_mps": "mean landing speed [m/s]",
}


def _axes(params: list[str], d: dict, x: str | None, y: str | None):
    varied = [p for p in params if len(set(map(str, d[p]))) > 1]
    for name, v in (("--x", x), ("--y", y)):
        if v is not None and v not in params:
            raise SpecError(
                f"{name} = {v!r} is not a swept field{did_you_mean(v, params)}; "
                f"allowed: {params}"
            )
    x = x or (varied[0] if varied else None)
    if y is None:
        rest = [p for p in varied if p != x]
        y = rest[0] if rest else None
    return x, y


def plot(
    out: str | Path,
    *,
    x: str | None = None,
    y: str | None = None,
    metrics: list[str] | tuple[str, ...] = ("success_rate", "speed_mean_mps"),
    force: bool = False,
) -> list[Path]:
    """One PNG per metric in DIR/plots: a heatmap over (x, y) when both axes
    are grid-like, a scatter when the points are random samples, a line over
    x alone for a one-field sweep. Points that share (x, y) but differ in
    other fields are averaged. Existing plots of these metrics are replaced
    only with force. Returns the files written."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import pyarrow.parquet as pq

    out = Path(out)
    man = out / MANIFEST
    if not out.is_dir():
        what = "does not exist" if not out.exists() else "is a file"
        raise FileNotFoundError(
            f"{str(out)!r} {what}: pass the --out DIR of a `khr3hv sweep`"
        )
    if not man.is_file():
        raise FileNotFoundError(
            f"{str(out)!r} is not a sweep directory (no {MANIFEST})"
        )
    if not (out / SUMMARY_FILES[0]).exists():
        raise FileNotFoundError(f"{out} has no {SUMMARY_FILES[0]}: finish the sweep")
    try:
        manifest = json.loads(man.read_text(encoding="utf-8"))
        params = manifest["params"]
        if not isinstance(params, list):
            raise TypeError
    except (OSError, UnicodeDecodeError, ValueError, TypeError, KeyError):
        raise SpecError(
            f"{str(man)!r} is not a khr3hv sweep manifest (unreadable, or no "
            "params list)"
        ) from None
    try:
        d = pq.read_table(out / SUMMARY_FILES[0]).to_pydict()
    except (OSError, ValueError) as e:  # pyarrow's ArrowInvalid is a ValueError
        why = str(e).strip().splitlines()[0][:160] if str(e).strip() else type(e)
        raise SpecError(
            f"{str(out / SUMMARY_FILES[0])!r} is not a readable Parquet table "
            f"({why}): rerun the sweep to rebuild it"
        ) from None
    for m in metrics:
        if m not in d or m in params or m == "point_id":
            allowed = [c for c in d if c not in params and c != "point_id"]
            raise SpecError(
                f"metric {m!r} is not a summary column{did_you_mean(m, allowed)}; "
                f"allowed: {allowed}"
            )
    x, y = _axes(params, d, x, y)
    logs = _log_fields(manifest.get("spec"))
    clash = [f"{m}.png" for m in metrics if (out / "plots" / f"{m}.png").exists()]
    if clash and not force:
        raise SpecError(
            f"{str(out / 'plots')!r} already holds {', '.join(clash)}: pass "
            "--force to replace them"
        )
    (out / "plots").mkdir(exist_ok=True)
    files = []
    for m in metrics:
        fig, ax = plt.subplots(figsize=(6, 4.5), layout="constrained")
        val = np.asarray(d[m], float)
        label = LABELS.get(m, m)
        if x is None:
            ax.bar([str(p) for p in d["point_id"]], val)
            ax.set_xlabel("point")
            ax.set_ylabel(label)
        elif y is None:
            xs = _sorted_unique(d[x])
            ys = [_mean(val, [str(v) == str(u) for v in d[x]]) for u in xs]
            if x in logs or all(isinstance(u, int | float) for u in xs):
                ax.plot(xs, ys, "o-")  # a numeric axis, spaced by value
                if x in logs:
                    _log_axis(ax, ax.xaxis)
            else:
                ax.plot([str(u) for u in xs], ys, "o-")
            ax.set_xlabel(axis_label(x))
            ax.set_ylabel(label)
        else:
            xs, ys = _sorted_unique(d[x]), _sorted_unique(d[y])
            # a rate's colours span its whole range: all-1 is not "0.9-1.1"
            span = {"vmin": 0.0, "vmax": 1.0} if m.endswith("_rate") else {}
            if len(xs) * len(ys) > 4 * len(val):  # random samples: no grid
                sc = ax.scatter(d[x], d[y], c=val, cmap="viridis", s=40, **span)
                fig.colorbar(sc, ax=ax, label=label)
                # a log-sampled field on a log axis (a grid's cells are even)
                for axis in [a for f, a in ((x, ax.xaxis), (y, ax.yaxis)) if f in logs]:
                    _log_axis(ax, axis)
            else:
                grid = np.full((len(ys), len(xs)), np.nan)
                for j, vy in enumerate(ys):
                    for i, vx in enumerate(xs):
                        sel = [
                            str(a) == str(vx) and str(b) == str(vy)
                            for a, b in zip(d[x], d[y], strict=True)
                        ]
                        grid[j, i] = _mean(val, sel)
                im = ax.imshow(
                    grid, origin="lower", aspect="auto", cmap="viridis", **span
                )
                for j in range(len(ys)):
                    for i in range(len(xs)):
                        if math.isfinite(grid[j, i]):
                            ax.text(
                                i,
                                j,
                                f"{grid[j, i]:.3g}",
                                ha="center",
                                va="center",
                                color="w",
                                fontsize=8,
                            )
                ax.set_xticks(range(len(xs)), [_tick(v) for v in xs])
                ax.set_yticks(range(len(ys)), [_tick(v) for v in ys])
                fig.colorbar(im, ax=ax, label=label)
            ax.set_xlabel(axis_label(x))
            ax.set_ylabel(axis_label(y))
        ax.set_title(label)
        path = out / "plots" / f"{m}.png"
        atomic_write(path, lambda f, fig=fig: fig.savefig(f, format="png", dpi=100))
        plt.close(fig)
        files.append(path)
    return files


def _log_axis(ax, axis) -> None:
    """A log scale labelled at the decades only (minor labels overlap)."""
    from matplotlib.ticker import NullFormatter

    (ax.set_xscale if axis is ax.xaxis else ax.set_yscale)("log")
    axis.set_minor_formatter(NullFormatter())


def _log_fields(spec) -> set[str]:
    """Fields sampled on a log scale: `log = true` in a random range, or a
    grid of positive values spanning a factor of 10 or more in equal ratios."""
    out = set()
    try:
        for path, r in spec["random"]["ranges"]:
            if isinstance(r, dict) and r.get("log"):
                out.add(path)
        for path, vals in spec["grid"]:
            v = np.asarray(sorted(vals), float) if len(vals) > 2 else None
            if v is not None and v[0] > 0 and v[-1] >= 10 * v[0]:
                ratio = v[1:] / v[:-1]
                if np.allclose(ratio, ratio[0], rtol=0.05):
                    out.add(path)
    except (TypeError, KeyError, ValueError):
        pass  # an older manifest: linear axes
    return out


def _sorted_unique(vals: list) -> list:
    u = list(dict.fromkeys(vals))
    try:
        return sorted(u)
    except TypeError:
        return u


def _mean(val: np.ndarray, sel) -> float:
    a = val[np.asarray(sel, bool)]
    a = a[np.isfinite(a)]
    return float(a.mean()) if len(a) else math.nan


def _tick(v) -> str:
    return f"{v:.3g}" if isinstance(v, float) else str(v)
