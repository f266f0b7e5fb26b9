"""The analyzer's serial capture: the firmware's stream format, the reader on a
pseudo-terminal, the CSV writer."""

import os
import threading
import time
import tty
from pathlib import Path

import numpy as np
import pytest

from khr3hv import hardware

FIXTURE = Path(__file__).parent / "fixtures" / "analyzer_stream.csv"


def _fixture_rows():
    lines = FIXTURE.read_text().splitlines()
    return lines, [tuple(map(int, s.split(","))) for s in lines[2:]]


def test_fixture_is_the_firmware_format():
    lines, rows = _fixture_rows()
    assert lines[0].startswith(hardware.BANNER)
    assert hardware.parse_banner(lines[0])["rate_hz"] == 100
    assert lines[1] == hardware.HEADER
    assert len(rows) == 120 and all(hardware.parse_row(s) for s in lines[2:])


@pytest.mark.parametrize(
    "line",
    [
        "",
        "1,2",
        "1,2,3,4",
        "a,b,c",
        "1,2,1024",
        "-1,2,3",
        "1,-2,3",
        "1.5,2,3",
        str(1 << 32) + ",1,1",
    ],
)
def test_parse_row_rejects(line):
    assert hardware.parse_row(line) is None


def _play(master, chunks, *, opened, close=True, done=None, delay=0.002):
    """Write chunks to the pty's master once the port is open (pyserial
    flushes the input when it opens it), then, if close, close the master
    once done() says the reader has everything it should."""

    def run():
        opened.wait()
        for c in chunks:
            os.write(master, c)
            time.sleep(delay)
        if close:
            while done is not None and not done():
                time.sleep(0.01)
            os.close(master)

    th = threading.Thread(target=run, daemon=True)
    th.start()
    return th


class _Port:
    """What the test sees of hardware.record's serial port: `opened` is set
    once it is open, `chunks` holds every readline() result so far."""

    def __init__(self):
        self.opened, self.chunks = threading.Event(), []


@pytest.fixture
def port(monkeypatch):
    import serial

    seen, real = _Port(), serial.Serial

    def watched(*a, **kw):
        ser = real(*a, **kw)
        read = ser.readline

        def readline(*b, **k):
            chunk = read(*b, **k)
            seen.chunks.append(chunk)
            return chunk

        ser.readline = readline
        seen.opened.set()
        return ser

    monkeypatch.setattr(serial, "Serial", watched)
    return seen


def _pty():
    master, slave = os.openpty()
    tty.setraw(slave)
    return master, slave, os.ttyname(slave)


def test_record_normal_stream(tmp_path, port):
    lines, rows = _fixture_rows()
    master, slave, name = _pty()
    th = _play(
        master, [(s + "\r\n").encode() for s in lines], opened=port.opened, close=False
    )
    out = tmp_path / "rec.csv"
    stats = hardware.record(name, out, max_rows=len(rows), timeout=0.1)
    th.join()
    os.close(master)
    os.close(slave)
    assert stats.rows == len(rows) and stats.malformed == 0
    assert not stats.disconnected and stats.banners[0]["adc_bits"] == 10
    log = hardware.load_csv(out)
    assert np.array_equal(log.counts, np.array(rows)[:, 1:])
    # the fixture crosses the micros() wrap: time still rises at 10 ms
    np.testing.assert_allclose(np.diff(log.t), 0.01, atol=1e-9)


def test_record_malformed_and_disconnect(tmp_path, port):
    lines, rows = _fixture_rows()
    garbage = [b"\xff\xfe\x00garbage\n", b"12,34\n", b"1,2,3,4\n", b"9,9,5000\n"]
    chunks = [(s + "\n").encode() for s in lines[:52]]
    chunks[10:10] = garbage
    t_mid = str(int(chunks[29].split(b",")[0]) + 5000).encode()
    chunks[30:30] = [t_mid[:4], t_mid[4:] + b",100,101\n"]  # split: kept
    chunks.append(b"4294,1")  # cut off by the disconnect
    master, slave, name = _pty()
    os.close(slave)
    got = []
    # the master closes once the reader has had the last, cut-off line
    th = _play(
        master, chunks, opened=port.opened, done=lambda: b"4294,1" in port.chunks
    )
    out = tmp_path / "rec.csv"
    stats = hardware.record(name, out, timeout=0.05, on_row=lambda *a: got.append(a))
    th.join()
    assert stats.disconnected and "lost" in stats.error
    assert stats.malformed == len(garbage) + 1
    assert stats.rows == 51 == len(got)
    log = hardware.load_csv(out)  # data so far kept, file well-formed
    assert len(log.t) == 51 and [100, 101] in log.counts.tolist()
    np.testing.assert_allclose(got[0][1], rows[0][1] * 5.0 / 1024)


class _FakeSerial:
    """A port that sends the fixture's banner, header, one garbage line and
    `rows` rows, then its user presses Ctrl-C."""

    rows = 50

    def __init__(self, *a, **k):
        lines, _ = _fixture_rows()
        self.lines = [s.encode() + b"\n" for s in lines[:2]] + [b"9,9\n"]
        self.lines += [s.encode() + b"\n" for s in lines[2 : 2 + self.rows]]

    def readline(self):
        if not self.lines:
            raise KeyboardInterrupt
        return self.lines.pop(0)

    def close(self):
        pass


@pytest.mark.parametrize("where", ["reading", "between write and count"])
def test_record_ctrl_c_reports_the_rows_in_the_file(
    tmp_path, monkeypatch, capsys, where
):
    import serial

    from khr3hv import cli

    monkeypatch.setattr(serial, "Serial", _FakeSerial)
    if where != "reading":
        # Ctrl-C just after the 50th row reached the file
        row = hardware.LogWriter.row

        def row_then_interrupt(self, *a):
            row(self, *a)
            if self.rows == 50:
                raise KeyboardInterrupt

        monkeypatch.setattr(hardware.LogWriter, "row", row_then_interrupt)
        monkeypatch.setattr(_FakeSerial, "rows", 60)
    out = tmp_path / "rec.csv"
    assert cli.main(["record", "--port", "fake", "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert len(hardware.load_csv(out).t) == 50 == hardware.count_rows(out)
    assert "stopped" in err
    assert f"50 rows written to {out}; 1 malformed lines skipped" in err, err


def test_record_port_missing_keeps_no_file(tmp_path):
    out = tmp_path / "rec.csv"
    with pytest.raises(OSError, match="cannot open serial port"):
        hardware.record(str(tmp_path / "nope"), out)
    assert not out.exists()


def test_writer_never_truncates(tmp_path):
    out = tmp_path / "old.csv"
    out.write_text("precious\n")
    with pytest.raises(FileExistsError, match="already exists"):
        hardware.LogWriter(out)
    with pytest.raises(FileExistsError):
        hardware.record("/dev/null", out)
    assert out.read_text() == "precious\n"


def test_writer_flushes_each_line(tmp_path):
    out = tmp_path / "w.csv"
    w = hardware.LogWriter(out)
    w.comment("khr3hv-analyzer 1")
    w.row(1, 2, 3)
    assert out.read_text().splitlines() == [
        "# khr3hv-analyzer 1",
        hardware.HEADER,
        "1,2,3",
    ]
    w.close()
