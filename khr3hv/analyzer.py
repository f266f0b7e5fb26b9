"""The two-channel pressure-sensor analyzer: read the firmware's serial CSV,
load logs (real or simulated), detect each foot's contact events and measure
them as the simulation summary does (khr3hv.episode).

Stream format (firmware/analyzer/analyzer.ino, fixed by
tests/fixtures/analyzer_stream.csv): optional comment lines starting with
"#" (the banner "# khr3hv-analyzer 1 key=value ..." carries the rate and ADC
settings), the header "t_us,adc_l,adc_r", then one "micros,count,count" row
per sample. A recorded file has the same format.

Events from voltages alone (a real analyzer has no force ground truth):

- contact: V > v_contact, where v_contact is the sensor model's static V_out
  at episode.CONTACT_FORCE (the simulation's contact rule mapped through the
  sensor), raised for ADC logs to at least ADC_MARGIN counts above the
  model's unloaded V_out (ADC noise would otherwise flicker it), or a value
  given by the user.
- completed step: a contact that starts after at least episode.MIN_AIR_TIME
  out of contact. The simulation also asks for a lift of MIN_LIFT, which a
  pressure log cannot see.
- step duration: time between successive completed-step touchdowns (both
  feet, in time order); transit delay: from a completed step's touchdown to
  the first sample with V > v_ref (none if the foot lifts first).
- loading time: touchdown to the first sample at 90 % of that contact's peak
  rise above v_contact; unloading time: last sample at that level to lift-off.
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from khr3hv.episode import CONTACT_FORCE, MIN_AIR_TIME
from khr3hv.fit import TIME_MAX, VOLTS_MAX
from khr3hv.mcu import ADCConfig

BANNER = "# khr3hv-analyzer"
HEADER = "t_us,adc_l,adc_r"
DEFAULT_BAUD = 115200
# the Arduino's ADC is the simulated MCU's (khr3hv.mcu.ADCConfig)
ADC_BITS = ADCConfig.bits
ADC_REF_V = ADCConfig.full_scale
ADC_MARGIN = 2  # counts above the unloaded level for contact in ADC logs
PLATEAU = 0.9  # fraction of a contact's peak rise that ends loading
SIDES = ("left", "right")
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


# ---------------------------------------------------------------- writing


class LogWriter:
    """Appends lines to a new CSV file, flushed after each line so a crash
    keeps everything read so far. Refuses to open an existing file."""

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        try:
            self._f = open(self.path, "x", encoding="ascii", newline="\n")  # noqa: SIM115
        except FileExistsError:
            raise FileExistsError(
                f"output file {str(self.path)!r} already exists; "
                "choose a new name (recordings are never overwritten)"
            ) from None
        self._header = False
        self.rows = 0

    def comment(self, line: str) -> None:
        line = line.strip()
        self._write(line if line.startswith("#") else "# " + line)

    def row(self, t_us: int, a: int, b: int) -> None:
        if not self._header:
            self._write(HEADER)
            self._header = True
        self._write(f"{t_us},{a},{b}")
        self.rows += 1

    def _write(self, line: str) -> None:
        self._f.write(line + "\n")
        self._f.flush()

    def close(self) -> None:
        if not self._f.closed:
            if not self._header:
                self._write(HEADER)
            self._f.close()

    def __enter__(self) -> LogWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


# ---------------------------------------------------------------- recording


@dataclass
class RecordStats:
    """rows written, malformed lines skipped (with up to 5 examples), whether
    the port vanished, and the error that ended the recording (None when it
    ended by duration/row limit or interruption)."""

    rows: int = 0
    malformed: int = 0
    examples: list[str] = field(default_factory=list)
    disconnected: bool = False
    error: str | None = None
    banners: list[dict] = field(default_factory=list)


def counts_to_volts(counts, adc_bits: int = ADC_BITS, adc_ref_v: float = ADC_REF_V):
    """counts * lsb with lsb = ref / 2^bits: the inverse used by khr3hv.mcu."""
    return np.asarray(counts, dtype=float) * (adc_ref_v / (1 << adc_bits))


def record_stream(
    readline: Callable[[], bytes],
    writer: LogWriter,
    *,
    duration: float | None = None,
    max_rows: int | None = None,
    on_row: Callable[[float, float, float], None] | None = None,
    clock: Callable[[], float] = time.monotonic,
    stats: RecordStats | None = None,
) -> RecordStats:
    """Copy rows from readline() (bytes of one line, b"" on a read timeout)
    into writer until duration [s] / max_rows, or until readline raises
    (a vanished port: stats.disconnected, stats.error). on_row gets
    (t [s], V_left, V_right) of each row. stats, if given, is filled in
    place, so a caller interrupted (Ctrl-C) still has the counts so far."""
    import serial

    stats = RecordStats() if stats is None else stats
    bits, ref = ADC_BITS, ADC_REF_V
    start = clock()
    partial = b""
    while True:
        if duration is not None and clock() - start >= duration:
            break
        if max_rows is not None and stats.rows >= max_rows:
            break
        try:
            chunk = readline()
        except (serial.SerialException, OSError) as e:
            stats.disconnected = True
            stats.error = f"serial port lost: {e}"
            if partial:  # the line cut off by the disconnect
                stats.malformed += 1
                stats.examples.append(partial[:80].decode("ascii", "replace"))
            break
        if not chunk:
            continue
        partial += chunk
        if not partial.endswith(b"\n"):
            continue  # timed out mid-line: wait for the rest
        raw, partial = partial, b""
        try:
            line = raw.decode("ascii").strip()
        except UnicodeDecodeError:
            line = None
        if line == "" or line == HEADER:
            continue
        if line is not None and line.startswith("#"):
            if line.startswith(BANNER):
                meta = parse_banner(line)
                stats.banners.append(meta)
                bits = int(meta.get("adc_bits", bits))
                ref = float(meta.get("adc_ref_v", ref))
            writer.comment(line)
            continue
        row = None if line is None else parse_row(line, bits)
        if row is None:
            stats.malformed += 1
            if len(stats.examples) < 5:
                stats.examples.append(raw[:80].decode("ascii", "replace").strip())
            continue
        writer.row(*row)
        stats.rows += 1
        if on_row is not None:
            v = counts_to_volts(row[1:], bits, ref)
            on_row(row[0] * 1e-6, float(v[0]), float(v[1]))
    return stats


def record(
    port: str,
    out: str | os.PathLike,
    *,
    baud: int = DEFAULT_BAUD,
    duration: float | None = None,
    max_rows: int | None = None,
    on_row: Callable[[float, float, float], None] | None = None,
    timeout: float = 0.2,
    stats: RecordStats | None = None,
) -> RecordStats:
    """Record the analyzer on serial `port` into a new CSV `out` (stats as
    for record_stream).

    The output is created before the port is opened, so an existing file
    fails fast and is never touched. A port that cannot be opened raises
    OSError (the empty output is removed); one that vanishes mid-recording
    ends it with stats.disconnected, keeping the rows so far.
    """
    import serial

    if not (isinstance(baud, int) and baud > 0):
        raise ValueError(f"baud = {baud!r}: must be a positive integer")
    writer = LogWriter(out)
    try:
        ser = serial.Serial(port, baud, timeout=timeout)
    except (serial.SerialException, OSError) as e:
        writer.close()
        Path(out).unlink()
        raise OSError(f"cannot open serial port {port!r}: {e}") from None
    try:
        with writer:
            return record_stream(
                ser.readline,
                writer,
                duration=duration,
                max_rows=max_rows,
                on_row=on_row,
                stats=stats,
            )
    finally:
        try:
            ser.close()
        except (serial.SerialException, OSError):
            pass


def count_rows(path: str | os.PathLike) -> int:
    """The data rows in a recorded file: lines other than blank ones,
    comments and the header."""
    n = 0
    with open(path, encoding="utf-8-sig", errors="replace") as f:
        for line in f:
            s = line.strip()
            n += bool(s) and not s.startswith("#") and s != HEADER
    return n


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


def _g(x: float) -> str:
    return f"{x:g}".replace("e+0", "e").replace("e+", "e")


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
                            f"must be a finite number in [{_g(-lim)}, {_g(lim)}] {unit}"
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


# ---------------------------------------------------------------- events


def contact_threshold(params=None) -> float:
    """The sensor model's static V_out at episode.CONTACT_FORCE."""
    from khr3hv.sensor import SensorParams, steady_state

    return float(steady_state(params or SensorParams(), CONTACT_FORCE)["V_out"])


def default_v_ref() -> float:
    from khr3hv.controllers.table2 import Table2Config

    return float(Table2Config().v_ref)


@dataclass
class FootEvents:
    """One foot's events [s]: every contact's (touchdown, lift-off) (lift-off
    nan if still in contact at the end), the completed steps' touchdowns and
    transit delays (nan: lifted before V_REF), and the loading/unloading
    times of completed steps' contacts that ended in the log."""

    contacts: list[tuple[float, float]]
    steps: np.ndarray
    delays: np.ndarray
    loading: np.ndarray
    unloading: np.ndarray


@dataclass
class Analysis:
    feet: list[FootEvents]
    v_contact: np.ndarray
    v_ref: float
    touchdowns: np.ndarray  # completed steps, both feet, in time order

    def summary(self) -> dict[str, float]:
        """Metrics named as in episode.EpisodeResult.metrics, plus per-foot
        loading/unloading means."""

        def mean(a):
            a = np.asarray(a, float)
            a = a[~np.isnan(a)]
            return float(a.mean()) if len(a) else math.nan

        d = np.concatenate([f.delays for f in self.feet])
        out = {
            "steps": len(self.touchdowns),
            "mean_step_s": mean(np.diff(self.touchdowns)),
            "mean_transit_delay_s": mean(d),
            "transit_delays_measured": int((~np.isnan(d)).sum()),
        }
        for side, f in zip(SIDES, self.feet, strict=True):
            out[f"steps_{side[0]}"] = len(f.steps)
            out[f"mean_transit_delay_{side[0]}_s"] = mean(f.delays)
            out[f"mean_loading_{side[0]}_s"] = mean(f.loading)
            out[f"mean_unloading_{side[0]}_s"] = mean(f.unloading)
        return out


def detect_foot(
    t: np.ndarray,
    v: np.ndarray,
    *,
    v_contact: float,
    v_ref: float,
    min_air: float = MIN_AIR_TIME,
) -> FootEvents:
    """Events of one foot's voltage v(t); see the module docstring. As in
    the simulation, the foot counts as in contact before the first sample:
    a log that starts in the air lifts at its first sample."""
    t = np.asarray(t, float)
    c = np.asarray(v, float) > v_contact
    # contact segments [i0, i1): onsets and ends
    edges = np.diff(np.concatenate([c[:1], c, [False]]).astype(np.int8))
    on = np.flatnonzero(edges == 1)
    off = np.flatnonzero(edges == -1)
    if c[0]:
        on = np.concatenate([[0], on])
    contacts, steps, delays, loading, unloading = [], [], [], [], []
    eps = 1e-9
    for i0, i1 in zip(on, off, strict=True):
        t_off = t[i1] if i1 < len(t) else math.nan
        contacts.append((float(t[i0]), float(t_off)))
        if i0 == 0:
            continue  # in contact from the start: not a landing
        # out of contact since the sample after the previous contact (the
        # start counts as contact, as in the simulation)
        j = i0 - 1
        while j >= 0 and not c[j]:
            j -= 1
        first_air = t[j + 1]
        if t[i0] - first_air < min_air - eps:
            continue
        steps.append(t[i0])
        seg = v[i0:i1]
        above = np.flatnonzero(seg > v_ref)
        delays.append(t[i0 + above[0]] - t[i0] if len(above) else math.nan)
        if i1 < len(t):
            level = v_contact + PLATEAU * (seg.max() - v_contact)
            hi = np.flatnonzero(seg >= level)
            loading.append(t[i0 + hi[0]] - t[i0])
            unloading.append(t[i1] - t[i0 + hi[-1]])
    return FootEvents(
        contacts=contacts,
        steps=np.array(steps, float),
        delays=np.array(delays, float),
        loading=np.array(loading, float),
        unloading=np.array(unloading, float),
    )


def analyze(
    log: Log,
    *,
    v_contact=None,
    v_ref: float | None = None,
    params=None,
    min_air: float = MIN_AIR_TIME,
) -> Analysis:
    """Detect both feet's events in `log`. v_contact: one value or one per
    foot [V] (default: see the module docstring); v_ref [V] (default: the
    table2 controller's)."""
    if v_contact is None:
        vc = contact_threshold(params)
        if math.isfinite(log.lsb):  # ADC data: keep 2 counts above unloaded
            from khr3hv.sensor import SensorParams, steady_state

            v0 = float(steady_state(params or SensorParams(), 0.0)["V_out"])
            vc = max(vc, v0 + ADC_MARGIN * log.lsb)
    else:
        vc = v_contact
    vc = np.broadcast_to(np.asarray(vc, float), (2,)).copy()
    vr = default_v_ref() if v_ref is None else float(v_ref)
    if not np.all(np.isfinite(vc)) or not math.isfinite(vr):
        raise ValueError("v_contact and v_ref must be finite volts")
    if np.any(vc >= vr):
        raise ValueError(
            f"v_contact = {vc.tolist()} V must be below v_ref = {vr} V: "
            "contact is detected before the load reaches V_REF"
        )
    check_contact_threshold(log, vc, given=v_contact is not None)
    feet = [
        detect_foot(log.t, log.v[:, j], v_contact=vc[j], v_ref=vr, min_air=min_air)
        for j in range(2)
    ]
    td = np.sort(np.concatenate([f.steps for f in feet]))
    return Analysis(feet=feet, v_contact=vc, v_ref=vr, touchdowns=td)


# a foot whose samples are above its contact threshold this much of the time
# while its voltage swings by SWING_V or more (it is lifted and loaded, not
# standing) never leaves the ground in the log's eyes: the threshold is below
# the unloaded level of the sensor that recorded it
ALWAYS_IN_CONTACT = 0.99
SWING_V = 0.1  # [V]: 20 ADC counts


def check_contact_threshold(log: Log, vc: np.ndarray, given: bool) -> None:
    """ValueError naming the foot, its baseline and the fix when a walking
    foot's contact threshold lies below the log's unloaded level (a sensor
    preset that does not match the sensor that recorded it)."""
    if len(log.t) < 10:
        return
    for j, side in enumerate(("left", "right")):
        v = np.asarray(log.v[:, j], float)
        above = float(np.mean(v > vc[j]))
        if above < ALWAYS_IN_CONTACT:
            continue
        base, top = np.percentile(v, [5, 95])
        if top - base < SWING_V:
            continue  # standing, or one foot always loaded: a log with no steps
        source = "--v-contact" if given else "the sensor preset's contact level"
        raise ValueError(
            f"{side} foot: {100 * above:.0f} % of the samples are above the "
            f"contact threshold {vc[j]:.4g} V ({source}), so no step can be "
            f"seen; the log's unloaded level is about {base:.4g} V: give the "
            "--sensor preset of the sensor that recorded it, or --v-contact "
            "a little above that level"
        )


# ---------------------------------------------------------------- plotting


def plot(items: list[tuple[Log, Analysis]], path: str | os.PathLike) -> Path:
    """The paper's Fig. 6f: V_L, V_R against time with V_REF, touchdowns and
    transit delays shaded; one panel per log (real above simulated)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(
        len(items), 1, figsize=(9, 2.8 * len(items)), sharex=True, squeeze=False
    )
    colors = ("tab:blue", "tab:red")
    for ax, (log, an) in zip(axes[:, 0], items, strict=True):
        for j, side in enumerate(SIDES):
            ax.plot(
                log.t, log.v[:, j], color=colors[j], lw=1, label=f"V_{side[0].upper()}"
            )
            f = an.feet[j]
            for td, d in zip(f.steps, f.delays, strict=True):
                ax.axvline(td, color=colors[j], lw=0.5, ls=":")
                if not math.isnan(d):
                    ax.axvspan(td, td + d, color=colors[j], alpha=0.15, lw=0)
        ax.axhline(an.v_ref, color="k", ls="--", lw=0.8, label="V_REF")
        s = an.summary()
        ax.set_title(
            f"{log.label}: {s['steps']} steps, mean step {s['mean_step_s']:.3f} s, "
            f"mean transit delay {s['mean_transit_delay_s'] * 1e3:.0f} ms",
            fontsize=9,
        )
        ax.set_ylabel("V_out [V]")
        ax.legend(loc="upper right", fontsize=8)
    axes[-1, 0].set_xlabel("time [s]  (dotted: touchdown, shaded: transit delay)")
    fig.tight_layout()
    from khr3hv.plots import save_new

    return save_new(fig, path)
