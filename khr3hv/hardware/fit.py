"""Calibration: fit the FlexiForce model (khr3hv.sensor) to measured data by
bounded least squares, and read/write sensor presets as TOML.

Identifiability. The static V_out(F) depends on ks, kn, pi (and geometry)
only through combinations: scaling ks by s, kn by s^3 and pi by s changes z
by 1/s and pi*sigma by a relative O(z/L) ~ 1e-4 only, and with ms and bs
also scaled by s eq. (1) is exactly invariant. So ks is held fixed (at the
base preset's value; geometry and circuit are fixed too) and the fit frees

- static data (force_n, v_out): r0, pi, kn (STATIC_FREE);
- a time series (t_s, force_n, v_out): those and ms, bs (DYNAMIC_FREE).

A fitted pi or kn is therefore only meaningful together with its ks.
"""

from __future__ import annotations

import dataclasses
import math
import os
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from khr3hv.fields import compact, load_toml
from khr3hv.sensor import SensorParams, deflection, readout, steady_state

# data limits: a sensor readout [V] within +-VOLTS_MAX (far beyond any
# supply), forces [N] in [0, FORCE_MAX] (a high-force A201 reads 4448 N),
# times [s] within +-TIME_MAX
VOLTS_MAX = 50.0
FORCE_MAX = 1e4
TIME_MAX = 1e6
STATIC_FREE = ("r0", "pi", "kn")
DYNAMIC_FREE = ("r0", "pi", "kn", "ms", "bs")
# bounds of each fittable field
BOUNDS: dict[str, tuple[float, float]] = {
    "r0": (1e3, 1e9),
    "pi": (0.0, 1e-4),
    "kn": (0.0, 1e22),
    "ks": (1e3, 1e10),
    "ms": (1e-9, 1.0),
    "bs": (0.0, 1e5),
    "rm": (1.0, 1e8),
    "rmin": (1.0, 1e6),
}


# ---------------------------------------------------------------- data


@dataclass
class FitData:
    """kind "static" (force [N] -> v [V]) or "dynamic" (t [s], force, v)."""

    kind: str
    force: np.ndarray
    v: np.ndarray
    t: np.ndarray | None = None
    comments: tuple[str, ...] = ()


# allowed range and unit of each data column
LIMITS = {
    "t_s": (-TIME_MAX, TIME_MAX, "s"),
    "force_n": (0.0, FORCE_MAX, "N"),
    "v_out": (-VOLTS_MAX, VOLTS_MAX, "V"),
}


def _check_value(col: str, x: float, name: str) -> None:
    lo, hi, unit = LIMITS[col]
    if not (math.isfinite(x) and lo <= x <= hi):
        raise ValueError(
            f"{name} = {x!r} is out of range: must be a finite number in "
            f"[{compact(lo)}, {compact(hi)}] {unit}"
        )


def check_data(data: FitData) -> None:
    """Every value finite and within LIMITS, columns of equal length, time
    increasing: an error naming the column and index."""
    cols = {"force_n": data.force, "v_out": data.v}
    if data.kind == "dynamic":
        cols["t_s"] = data.t
    elif data.kind != "static":
        raise ValueError(
            f"kind = {data.kind!r} is out of range: must be one of "
            "['static', 'dynamic']"
        )
    n = len(data.v)
    for col, a in cols.items():
        a = np.asarray(a, float)
        if a.shape != (n,):
            raise ValueError(f"{col} has shape {a.shape}; expected ({n},)")
        lo, hi, _ = LIMITS[col]
        bad = np.flatnonzero(~(np.isfinite(a) & (a >= lo) & (a <= hi)))
        if len(bad):
            _check_value(col, float(a[bad[0]]), f"{col}[{bad[0]}]")
    if data.kind == "dynamic" and np.any(np.diff(data.t) <= 0):
        raise ValueError("column t_s must increase")


def load_data(path: str | os.PathLike) -> FitData:
    """A CSV with header force_n,v_out (static table) or t_s,force_n,v_out
    (time series); lines starting with # are comments."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no such file: {str(path)!r}")
    header, rows, comments = None, [], []
    with open(path, encoding="utf-8-sig") as f:  # a byte-order mark allowed
        for n, line in enumerate(f, 1):
            s = line.strip()
            if not s:
                continue
            if s.startswith("#"):
                comments.append(s)
                continue
            if header is None:
                header = tuple(x.strip() for x in s.split(","))
                if header not in (("force_n", "v_out"), ("t_s", "force_n", "v_out")):
                    raise ValueError(
                        f"{path.name}: line {n}: header {s!r}; expected "
                        "'force_n,v_out' or 't_s,force_n,v_out'"
                    )
                continue
            try:
                r = [float(x) for x in s.split(",")]
            except ValueError:
                r = []
            if len(r) != len(header):
                raise ValueError(f"{path.name}: line {n}: malformed row {s!r}")
            for col, x in zip(header, r, strict=True):
                _check_value(col, x, f"{path.name}: line {n}: {col}")
            rows.append(r)
    if header is None:
        raise ValueError(f"{path.name}: no header line")
    a = np.array(rows, float).reshape(-1, len(header))
    if len(header) == 2:
        data = FitData("static", a[:, 0], a[:, 1], comments=tuple(comments))
    else:
        if np.any(np.diff(a[:, 0]) <= 0):
            raise ValueError(f"{path.name}: column t_s must increase")
        data = FitData("dynamic", a[:, 1], a[:, 2], a[:, 0], tuple(comments))
    return data


# ---------------------------------------------------------------- models


def model_static(params: SensorParams, force) -> np.ndarray:
    """V_out at rest under each force [N]."""
    return steady_state(params, force)["V_out"]


# substeps of model_dynamic per sample interval: each is exact for the film
# linearised at its start (as the plugin's step), so it is stable at any
# stiffness; SUBSTEPS_MAX bounds the work to the data's length
SUBSTEPS_MAX = 32
# a substep spans at most this many radians of the film's natural frequency
# (fewer when SUBSTEPS_MAX is reached: the film then settles within the
# interval and the substeps converge on its static deflection, a Newton
# iteration on the cubic spring)
SUBSTEP_PHASE = 0.1


def model_steps(params: SensorParams, t, force) -> tuple[np.ndarray, float]:
    """model_dynamic's substeps per sample interval (1..SUBSTEPS_MAX) and the
    rate omega [rad/s] that sets them (stiffness at the largest static
    deflection plus the damping rate)."""
    p = params
    zmax = float(deflection(p, max(float(np.max(force)), 0.0)))
    omega = math.sqrt((p.ks + 3 * p.kn * zmax * zmax) / p.ms) + p.bs / p.ms
    dt = np.diff(np.asarray(t, float))
    n = np.clip(np.ceil(omega * dt / SUBSTEP_PHASE), 1, SUBSTEPS_MAX)
    return n, omega


def _linear_step(p: SensorParams, f: float, dfdt: float, h: float, z: float, v: float):
    """(z, v) after h [s] from force f [N] rising at dfdt [N/s], exact for
    eq. (1) linearised at z: the damped oscillator about the moving
    equilibrium z_p(s) = z_eq(f + dfdt s) - bs r / k (r = dfdt / k its rate),
    so a film faster than the step tracks the force without lag."""
    keff = p.ks + 3 * p.kn * z * z
    a = keff / p.ms
    half = 0.5 * p.bs / p.ms
    rate = dfdt / keff  # dz_p/ds [m/s]
    lag = p.bs * rate / keff
    e0 = (p.ks * z + p.kn * z**3 - f) / keff + lag  # z - z_p(0)
    w0 = v - rate
    disc = half * half - a
    eh = math.exp(-half * h)
    if abs(disc) * h * h < 1e-8:
        c, s = eh * (1 + 0.5 * disc * h * h), eh * h * (1 + disc * h * h / 6)
    elif disc < 0:
        w = math.sqrt(-disc)
        c, s = eh * math.cos(w * h), eh * math.sin(w * h) / w
    else:
        q = math.sqrt(disc)
        slow = math.exp(-a / (q + half) * h)  # e^{(q - half) h} without cancellation
        fast = math.exp(-(q + half) * h)
        c, s = 0.5 * (slow + fast), 0.5 * (slow - fast) / q
    e1 = (c + s * half) * e0 + s * w0
    w1 = -s * a * e0 + (c - s * half) * w0
    return z - e0 + rate * h + e1, rate + w1


def model_dynamic(params: SensorParams, t, force) -> np.ndarray:
    """V_out(t) of eq. (1) from rest at t[0], force linear between samples:
    model_steps substeps per interval, each exact for the film linearised at
    its start under that linear force, so the cost is at most SUBSTEPS_MAX
    steps per sample whatever the stiffness."""
    t = np.asarray(t, float)
    force = np.asarray(force, float)
    steps, _ = model_steps(params, t, force)
    z = np.zeros(len(t))
    zi = vi = 0.0
    for i in range(1, len(t)):
        n = int(steps[i - 1])
        h = (t[i] - t[i - 1]) / n
        f0, df = force[i - 1], (force[i] - force[i - 1]) / n
        for k in range(n):
            zi, vi = _linear_step(params, f0 + k * df, df / h, h, zi, vi)
        z[i] = zi
    return readout(params, z)["V_out"]


def predict(params: SensorParams, data: FitData) -> np.ndarray:
    if data.kind == "static":
        return model_static(params, data.force)
    return model_dynamic(params, data.t, data.force)


# ---------------------------------------------------------------- fit


@dataclass
class FitResult:
    """The fitted params; per free field its value and standard error (from
    the Jacobian: s^2 (J^T J)^-1, s^2 = SSR / (n - p)); residuals [V] and
    their RMS; the correlation matrix and the condition number of the
    column-scaled Jacobian (large: not identifiable)."""

    params: SensorParams
    base: SensorParams
    kind: str
    free: tuple[str, ...]
    values: dict[str, float]
    stderr: dict[str, float]
    residuals: np.ndarray
    rms: float
    correlation: np.ndarray
    condition: float
    n: int
    message: str

    def not_finite(self) -> str | None:
        """What of the fitted values, standard errors and residual RMS is not
        finite (None: all are), e.g. an undetermined field's error."""
        items = [(f"{k} = {v!r}", v) for k, v in self.values.items()]
        items += [(f"std err of {k} = {e!r}", e) for k, e in self.stderr.items()]
        items.append((f"residual rms = {self.rms!r}", self.rms))
        bad = [s for s, x in items if not math.isfinite(x)]
        return ", ".join(bad) or None

    def report(self) -> str:
        lines = [
            f"{self.kind} fit of {', '.join(self.free)} on {self.n} points "
            f"(ks = {self.params.ks:.4g} N/m, geometry and circuit fixed)",
            f"{'field':>6}  {'value':>12}  {'std err':>10}  {'rel':>7}  base",
        ]
        for k in self.free:
            v, e = self.values[k], self.stderr[k]
            rel = e / abs(v) if v else math.inf
            lines.append(
                f"{k:>6}  {v:12.5g}  {e:10.3g}  {rel:7.2%}  {getattr(self.base, k):.5g}"
            )
        r = self.residuals
        lines.append(
            f"residuals: rms {self.rms * 1e3:.3f} mV, max |r| "
            f"{np.abs(r).max() * 1e3:.3f} mV; Jacobian condition {self.condition:.3g}"
        )
        return "\n".join(lines)


# residual evaluations per free field (scipy's default for "trf"), written
# out: with model_steps' bound, a fit's work is set by the data's length
MAX_NFEV = 100


def fit(
    data: FitData,
    base: SensorParams | None = None,
    free: tuple[str, ...] | None = None,
) -> FitResult:
    """Fit the `free` fields of `base` (default preset) to data, starting at
    base and bounded by BOUNDS."""
    from scipy.optimize import least_squares

    base = base or SensorParams()
    check_data(data)
    free = tuple(free or (STATIC_FREE if data.kind == "static" else DYNAMIC_FREE))
    bad = [k for k in free if k not in BOUNDS]
    if bad:
        raise ValueError(f"cannot fit {bad}; fittable fields: {sorted(BOUNDS)}")
    if data.kind == "static" and {"ms", "bs"} & set(free):
        raise ValueError("ms and bs need a time series (t_s,force_n,v_out)")
    if len(set(free)) != len(free) or not free:
        raise ValueError(f"free = {free}: give distinct fields")
    n, p = len(data.v), len(free)
    if n <= p:
        raise ValueError(f"{n} data points for {p} free fields: need more than {p}")
    scale = np.array([getattr(base, k) or BOUNDS[k][1] * 1e-3 for k in free])
    lo = np.array([BOUNDS[k][0] for k in free]) / scale
    hi = np.array([BOUNDS[k][1] for k in free]) / scale
    x0 = np.clip(np.array([getattr(base, k) for k in free]) / scale, lo, hi)

    def params_of(x):
        return base.replace(
            **{k: float(v * s) for k, v, s in zip(free, x, scale, strict=True)}
        )

    def resid(x):
        return predict(params_of(x), data) - data.v

    sol = least_squares(
        resid,
        x0,
        bounds=(lo, hi),
        method="trf",
        x_scale="jac",
        xtol=1e-12,
        ftol=1e-12,
        gtol=1e-12,
        diff_step=1e-6,
        max_nfev=MAX_NFEV * p,
    )
    fitted = params_of(sol.x)
    r = sol.fun
    J = sol.jac * (1 / scale)[None, :]  # d resid / d field
    dof = max(n - p, 1)
    s2 = float(r @ r) / dof
    norms = np.linalg.norm(J, axis=0)
    norms[norms == 0] = 1.0
    Jn = J / norms
    try:
        cov_n = np.linalg.inv(Jn.T @ Jn)
        # a nearly singular fit overflows here: its spread is inf, its
        # correlations unknown (nan), never a warning
        with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
            cov = cov_n / np.outer(norms, norms) * s2
            se = np.sqrt(np.clip(np.diag(cov), 0, None))
            d = np.sqrt(np.clip(np.diag(cov_n), 1e-300, None))
            corr = cov_n / np.outer(d, d)
        corr = np.where(np.isfinite(corr), np.clip(corr, -1, 1), np.nan)
        se = np.where(np.isnan(se), np.inf, se)
    except np.linalg.LinAlgError:
        se = np.full(p, np.inf)
        corr = np.full((p, p), np.nan)
    sv = np.linalg.svd(Jn, compute_uv=False)
    cond = float(sv[0] / sv[-1]) if sv[-1] > 0 else math.inf
    return FitResult(
        params=fitted,
        base=base,
        kind=data.kind,
        free=free,
        values={k: getattr(fitted, k) for k in free},
        stderr=dict(zip(free, map(float, se), strict=True)),
        residuals=r,
        rms=float(np.sqrt(np.mean(r * r))),
        correlation=corr,
        condition=cond,
        n=n,
        message=str(sol.message),
    )


# ---------------------------------------------------------------- presets


def to_toml(params: SensorParams, comments: list[str] | tuple[str, ...] = ()) -> str:
    """Every SensorParams field as a flat TOML table."""
    lines = [f"# {c}" for c in comments]
    for f in dataclasses.fields(params):
        v = getattr(params, f.name)
        lines.append(f'{f.name} = "{v}"' if isinstance(v, str) else f"{f.name} = {v!r}")
    return "\n".join(lines) + "\n"


def write_sensor_toml(
    params: SensorParams, path: str | os.PathLike, comments=()
) -> Path:
    """Write a sensor preset; an existing file is never overwritten."""
    path = Path(path)
    text = to_toml(params, comments)
    try:
        with open(path, "x", encoding="utf-8") as f:
            f.write(text)
    except FileExistsError:
        raise FileExistsError(
            f"preset file {str(path)!r} already exists; choose a new name"
        ) from None
    return path


def load_sensor_toml(path: str | os.PathLike) -> SensorParams:
    """A sensor preset from TOML: SensorParams fields at the top level or in
    a [sensor] table, optionally `base = "<preset name>"` for the fields not
    given (default: the default preset). Unknown fields and bad values fail
    naming the field."""
    from khr3hv.sensor import DEFAULT_PRESET, preset

    path = Path(path)
    with open(path, "rb") as f:
        try:
            doc = load_toml(f)
        except tomllib.TOMLDecodeError as e:
            raise ValueError(f"{path.name}: not valid TOML: {e}") from None
        except RecursionError:
            msg = f"{path.name}: malformed TOML: nested too deeply"
            raise ValueError(msg) from None
    table = doc.get("sensor", doc)
    if not isinstance(table, dict):
        raise ValueError(f"{path.name}: [sensor] must be a table")
    table = dict(table)
    base = table.pop("base", DEFAULT_PRESET)
    try:
        return preset(base).replace(**table)
    except (ValueError, TypeError) as e:
        raise ValueError(f"{path.name}: {e}") from None


# ---------------------------------------------------------------- plot


def plot(result: FitResult, data: FitData, path: str | os.PathLike) -> Path:
    """Data against the fitted model (the paper's Fig. 3a for a static
    table; V_out(t) with the force for a time series), residuals below."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, axr) = plt.subplots(
        2, 1, figsize=(6.5, 5.5), sharex=True, gridspec_kw={"height_ratios": [3, 1]}
    )
    if data.kind == "static":
        x, xl = data.force, "force [N]"
        f = np.linspace(0, max(data.force.max(), 1e-3), 300)
        ax.plot(f, model_static(result.params, f), "C1", label="fitted model")
        ax.plot(f, model_static(result.base, f), "C2--", lw=1, label="base preset")
        ax.plot(x, data.v, "k.", ms=4, label="data")
    else:
        x, xl = data.t * 1e6, "time [µs]"
        ax.plot(x, data.v, "k.", ms=2, label="data")
        ax.plot(x, predict(result.params, data), "C1", label="fitted model")
        axf = ax.twinx()
        axf.plot(x, data.force, "C7", lw=0.8)
        axf.set_ylabel("force [N]", color="C7")
    ax.set_ylabel("V_out [V]")
    # below the curves: a step response overshoots at the top left
    ax.legend(loc="lower right", fontsize=8)
    items = [
        f"{k} = {result.values[k]:.3g} ± {result.stderr[k]:.2g}" for k in result.free
    ]
    # at most three per line: five fields do not fit one 6.5 in title
    lines = [", ".join(items[i : i + 3]) for i in range(0, len(items), 3)]
    ax.set_title("\n".join(lines), fontsize=8)
    axr.plot(x, result.residuals * 1e3, "k.", ms=3)
    axr.axhline(0, color="C1", lw=0.8)
    axr.set_ylabel("resid. [mV]")
    axr.set_xlabel(xl)
    fig.tight_layout()
    from khr3hv.plots import save_new

    return save_new(fig, path)
