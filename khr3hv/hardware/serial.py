"""Capture: the analyzer's serial stream into a new CSV file (pyserial),
skipping and counting malformed lines, keeping what was read when the port
vanishes or the recording is interrupted."""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from khr3hv.hardware.logs import (
    ADC_BITS,
    ADC_REF_V,
    BANNER,
    HEADER,
    counts_to_volts,
    parse_banner,
    parse_row,
)

DEFAULT_BAUD = 115200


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
        raise ValueError(f"baud = {baud!r} is out of range: must be an integer >= 1")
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
