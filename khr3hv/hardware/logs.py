"""Reading the analyzer's logs: the firmware's serial CSV format (banner,
header, rows), and a two-foot voltage Log loaded from an analyzer or volts
CSV, a simulation trace (.npz, written by save_trace) or a recording (.rrd).

Stream format (firmware/analyzer/analyzer.ino, fixed by
tests/fixtures/analyzer_stream.csv): optional comment lines starting with
"#" (the banner "# khr3hv-analyzer 1 key=value ..." carries the rate and ADC
settings), the header "t_us,adc_l,adc_r", then one "micros,count,count" row
per sample. A recorded file has the same format.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from khr3hv.fields import compact
from khr3hv.hardware.fit import TIME_MAX, VOLTS_MAX
from khr3hv.mcu import ADCConfig

BANNER = "# khr3hv-analyzer"
HEADER = "t_us,adc_l,adc_r"
# the Arduino's ADC is the simulated MCU's (khr3hv.mcu.ADCConfig)
ADC_BITS = ADCConfig.bits
ADC_REF_V = ADCConfig.full_scale
_WRAP = 1 << 32  # micros() is an unsigned 32-bit counter
# a backward jump is the micros() wrap only if the step across it is at most
# this long (or 10 typical steps): a reset lands far from 2^32 us
WRAP_GAP_S = 1.0
# banner fields that change the volts: (low, high, integer, unit)
BANNER_LIMITS = {
    "adc_bits": (1, 24, True, ""),
    "adc_ref_v": (0.0, VOLTS_MAX, False, " V"),
}
VOLTS_COLUMNS = ("t_s", "v_l", "v_r")


# ---------------------------------------------------------------- parsing


def parse_banner(line: str) -> dict[str, float]:
    """key=value pairs of a banner line, numbers as float."""
    out: dict[str, float] = {}
    for tok in line[len(BANNER) :].split():
        k, sep, v = tok.partition("=")
        if sep:
            try:
                out[k] = float(v)
            except ValueError:
                continue
    return out


def parse_row(line: str, adc_bits: int = ADC_BITS) -> tuple[int, int, int] | None:
    """(t_us, adc_l, adc_r) of a data row, or None when it is not one:
    wrong field count, not integers, t_us outside 0..2^32-1, counts outside
    0..2^adc_bits-1."""
    parts = line.strip().split(",")
    if len(parts) != 3:
        return None
    try:
        t, a, b = (int(p) for p in parts)
    except ValueError:
        return None
    top = (1 << adc_bits) - 1
    if not (0 <= t < _WRAP and 0 <= a <= top and 0 <= b <= top):
        return None
    return t, a, b


def _check_counts(line: str, adc_bits: int, name: str, n: int) -> None:
    """Name an integer field of an analyzer row that is out of its range
    (the row is otherwise reported as malformed)."""
    parts = line.strip().split(",")
    if len(parts) != 3 or not all(p.strip().lstrip("-").isdigit() for p in parts):
        return
    tops = (_WRAP - 1, (1 << adc_bits) - 1, (1 << adc_bits) - 1)
    for col, p, top in zip(HEADER.split(","), parts, tops, strict=True):
        if not 0 <= int(p) <= top:
            what = "a micros() value" if col == "t_us" else f"a {adc_bits}-bit count"
            what = what.replace("-bit count", "-bit ADC count")
            raise ValueError(
                f"{name}: line {n}: {col} = {int(p)} is out of range: must be "
                f"{what} in [0, {top}]"
            )


def check_banner(line: str, where: str = "") -> dict[str, float]:
    """parse_banner(line), with the fields of BANNER_LIMITS checked: a value
    that is not a number in range is an error naming the field."""
    meta = parse_banner(line)
    raw = dict(t.partition("=")[::2] for t in line[len(BANNER) :].split() if "=" in t)
    for k, (lo, hi, integer, unit) in BANNER_LIMITS.items():
        if k not in raw:
            continue
        v = meta.get(k, math.nan)
        if integer:
            ok = math.isfinite(v) and v == int(v) and lo <= v <= hi
            allowed = f"an integer in [{lo}, {hi}]"
        else:
            ok = math.isfinite(v) and lo < v <= hi
            allowed = f"in ({lo:g}, {hi:g}]{unit}"
        if not ok:
            raise ValueError(
                f"{where}banner {k} = {raw[k]} is out of range: must be {allowed}"
            )
    return meta


def counts_to_volts(counts, adc_bits: int = ADC_BITS, adc_ref_v: float = ADC_REF_V):
    """counts * lsb with lsb = ref / 2^bits: the inverse used by khr3hv.mcu."""
    return np.asarray(counts, dtype=float) * (adc_ref_v / (1 << adc_bits))


# ---------------------------------------------------------------- loading


@dataclass
class Log:
    """A two-foot voltage log: t [s] (n,), v [V] (n, 2) left/right, counts
    (n, 2) or None, the ADC's lsb [V] (nan when unknown), a label, and
    metadata (banner keys, or a simulation's metrics)."""

    t: np.ndarray
    v: np.ndarray
    counts: np.ndarray | None = None
    lsb: float = math.nan
    label: str = ""
    meta: dict = field(default_factory=dict)


def load_csv(path: str | os.PathLike) -> Log:
    """An analyzer CSV (header t_us,adc_l,adc_r) or a voltage CSV (header
    t_s,v_l,v_r). The micros() wrap is undone (a jump back from within
    max(WRAP_GAP_S, 10 typical steps) of 2^32 us); time running backwards
    otherwise is an error naming the line, as are volts-CSV values that are
    not finite or out of range and out-of-range banner fields
    (BANNER_LIMITS)."""
    path = Path(path)
    meta: dict = {}
    rows: list[tuple] = []
    header = None
    # a byte-order mark (Windows editors) is skipped; other bytes never fail
    with open(path, encoding="utf-8-sig", errors="replace") as f:
        for n, line in enumerate(f, 1):
            s = line.strip()
            if not s:
                continue
            if s.startswith("#"):
                if s.startswith(BANNER):
                    meta.update(check_banner(s, f"{path.name}: line {n}: "))
                continue
            if header is None:
                header = s.replace(" ", "")
                if header not in (HEADER, "t_s,v_l,v_r"):
                    raise ValueError(
                        f"{path.name}: line {n}: header {s!r}; expected "
                        f"{HEADER!r} (analyzer) or 't_s,v_l,v_r' (volts)"
                    )
                continue
            if header == HEADER:
                r = parse_row(s, int(meta.get("adc_bits", ADC_BITS)))
                if r is None:
                    _check_counts(s, int(meta.get("adc_bits", ADC_BITS)), path.name, n)
            else:
                try:
                    r = tuple(float(x) for x in s.split(","))
                except ValueError:
                    r = None
                r = r if r is not None and len(r) == 3 else None
                for col, x in zip(VOLTS_COLUMNS, r or (0, 0, 0), strict=True):
                    lim, unit = (TIME_MAX, "s") if col == "t_s" else (VOLTS_MAX, "V")
                    if not (math.isfinite(x) and abs(x) <= lim):
                        raise ValueError(
                            f"{path.name}: line {n}: {col} = {x!r} is out of range: "
                            "must be a finite number in "
                            f"[{compact(-lim)}, {compact(lim)}] {unit}"
                        )
            if r is None:
                raise ValueError(f"{path.name}: line {n}: malformed row {s!r}")
            rows.append((n, *r))
    if len(rows) < 2:
        raise ValueError(f"{path.name}: needs at least 2 data rows, has {len(rows)}")
    a = np.array([r[1:] for r in rows], dtype=float)
    lines = [r[0] for r in rows]
    why = ""
    if header == HEADER:
        t_us = a[:, 0].astype(np.int64)
        d = np.diff(t_us)
        fwd = d[d > 0]
        gap = max(WRAP_GAP_S * 1e6, 10 * float(np.median(fwd)) if len(fwd) else 0)
        # only a jump from near 2^32 us to near 0 is the counter wrapping
        d = np.where((d < 0) & (d + _WRAP <= gap), d + _WRAP, d)
        back = np.flatnonzero(d < 0)
        if len(back):
            i = back[0]
            why = (
                f": back from {t_us[i]} to {t_us[i + 1]} us, not a micros() wrap "
                f"(that would be a step of {(d[i] + _WRAP) * 1e-6:.6g} s)"
            )
        bits = int(meta.get("adc_bits", ADC_BITS))
        ref = float(meta.get("adc_ref_v", ADC_REF_V))
        counts = a[:, 1:].astype(np.int64)
        t = np.concatenate([[0], np.cumsum(d)]) * 1e-6 + t_us[0] * 1e-6
        v, lsb = counts_to_volts(counts, bits, ref), ref / (1 << bits)
    else:
        t, v, counts, lsb = a[:, 0], a[:, 1:], None, math.nan
        d = np.diff(t)
    bad = np.flatnonzero(d <= 0)
    if len(bad):
        raise ValueError(
            f"{path.name}: line {lines[bad[0] + 1]}: time does not increase"
            f"{why if d[bad[0]] < 0 else ''}; device reset mid-log? split the file "
            "there"
        )
    return Log(t=t - t[0], v=v, counts=counts, lsb=lsb, label=path.name, meta=meta)


def save_trace(result, path: str | os.PathLike, sim: int = 0) -> Path:
    """Save simulation `sim` of an episode.run(trace=True) result as .npz
    (time, v_out, adc_counts, f_press, contact, metrics), for
    `khr3hv analyze ... --compare`. Refuses an existing file."""
    if result.trace is None:
        raise ValueError("result has no trace: run episode.run(..., trace=True)")
    n = len(result.seeds)
    if not 0 <= sim < n:
        raise ValueError(f"sim = {sim}: allowed 0..{n - 1}")
    path = Path(path)
    if path.suffix != ".npz":
        raise ValueError(f"trace path {str(path)!r} must end in .npz")
    tr = result.trace
    metrics = result.per_episode()[sim]
    with open(path, "xb") as f:
        np.savez(
            f,
            time=tr["time"],
            v_out=tr["v_out"][:, sim],
            adc_counts=tr["adc_counts"][:, sim],
            f_press=tr["f_press"][:, sim],
            contact=tr["contact"][:, sim],
            lsb=np.float64(result.config.adc.lsb),
            metrics=json.dumps(metrics),
        )
    return path


def load_npz(path: str | os.PathLike) -> Log:
    """A trace saved by save_trace: the ADC volts (what a real analyzer
    records), with the true V_out, f_press and the run's metrics in meta."""
    path = Path(path)
    try:
        z = np.load(path, allow_pickle=False)
    except (ValueError, OSError, EOFError) as e:
        raise ValueError(
            f"{path.name}: not a trace saved by khr3hv (an .npz of arrays): {e}"
        ) from None
    if not hasattr(z, "files"):  # a single .npy array, not an archive
        raise ValueError(f"{path.name}: not a trace saved by khr3hv (an .npz archive)")
    try:
        with z:
            missing = {"time", "v_out"} - set(z.files)
            if missing:
                raise ValueError(f"{path.name}: missing arrays {sorted(missing)}")
            t = np.asarray(z["time"], float)
            lsb = float(z["lsb"]) if "lsb" in z.files else math.nan
            counts = (
                z["adc_counts"].astype(np.int64) if "adc_counts" in z.files else None
            )
            v = (
                counts * lsb
                if counts is not None and math.isfinite(lsb)
                else z["v_out"]
            )
            meta = {"v_out_true": np.asarray(z["v_out"], float)}
            if "f_press" in z.files:
                meta["f_press"] = np.asarray(z["f_press"], float)
            if "metrics" in z.files:
                meta["metrics"] = json.loads(str(z["metrics"]))
    except ValueError as e:  # an object array: numpy refuses to unpickle it
        if str(e).startswith(path.name):
            raise
        raise ValueError(f"{path.name}: not a trace saved by khr3hv: {e}") from None
    if v.ndim != 2 or v.shape[1] != 2 or len(t) != len(v):
        raise ValueError(f"{path.name}: v_out has shape {v.shape}; expected (n, 2)")
    return Log(
        t=t - t[0],
        v=np.asarray(v, float),
        counts=counts,
        lsb=lsb,
        label=path.name,
        meta=meta,
    )


def load_rrd(path: str | os.PathLike) -> Log:
    """A simulation's recording.rrd, read with khr3hv.recording.read (read_frame,
    arrays): the ADC reading (logged in volts) as counts and volts, the
    true V_out and f_press and the run's ground-truth metrics in meta."""
    from khr3hv.recording import read

    try:
        a, scenario = read.arrays(read.read_frame(path))
    except read.RecordingError as e:
        raise ValueError(f"{Path(path).name}: {e}") from None
    adc = scenario.get("adc", {})
    bits = int(adc.get("bits", ADC_BITS))
    lsb = float(adc.get("full_scale", ADC_REF_V)) / (1 << bits)
    # the recording logs the ADC reading in volts (counts * lsb)
    counts = np.rint(np.asarray(a["adc"], float) / lsb).astype(np.int64)
    t = np.asarray(a["time"], float)
    meta = {"v_out_true": a["V_out"], "f_press": a["f_press"]}
    try:
        m = read.metrics(a, v_ref=scenario["_v_ref"], period=adc["period"])
        meta["metrics"] = {
            k: m[k] for k in ("steps", "mean_step_s", "mean_transit_delay_s")
        }
    except (KeyError, ValueError):
        pass
    return Log(
        t=t - t[0],
        v=counts * lsb,
        counts=counts,
        lsb=lsb,
        label=Path(path).name,
        meta=meta,
    )


def load(path: str | os.PathLike) -> Log:
    """A log by extension: .csv (analyzer or volts), .npz (save_trace), .rrd."""
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"no such file: {str(p)!r}")
    ext = p.suffix.lower()
    if ext == ".csv":
        return load_csv(p)
    if ext == ".npz":
        return load_npz(p)
    if ext == ".rrd":
        return load_rrd(p)
    raise ValueError(f"{p.name}: unknown log type {ext!r}; allowed .csv, .npz, .rrd")
