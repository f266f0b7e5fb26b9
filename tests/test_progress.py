"""khr3hv.progress: the one progress line of `run` (simulated seconds) and
`sweep` (episodes), on a terminal and off one."""

import io
import math

from khr3hv.progress import hms, run_progress, sweep_progress


class Tty(io.StringIO):
    def isatty(self):
        return True


def test_hms():
    assert hms(0) == "0:00:00" and hms(3661.4) == "1:01:01" and hms(-3) == "0:00:00"


def test_run_lines_at_quarters_and_at_the_end():
    s = io.StringIO()
    p = run_progress(1.0, stream=s)
    assert not p.tty
    for k in range(100):  # the last tick is one period short of the end
        p(k * 0.01)
    p.finish()
    lines = s.getvalue().splitlines()
    assert len(lines) == 4 and "\r" not in s.getvalue()
    assert [ln.split("%")[0].strip() for ln in lines] == ["25", "50", "75", "100"]
    assert all(ln.endswith(" left") for ln in lines), lines
    assert lines[-1] == "  100%  t =   1.00 / 1 s, 0:00:00 left"


def test_run_on_a_terminal_redraws_one_line():
    s = Tty()
    p = run_progress(1.0, stream=s)
    for k in range(100):
        p(k * 0.01)
    assert "100%" not in s.getvalue()
    p.finish()
    assert s.getvalue().count("\r") == 101
    assert s.getvalue().endswith("100%  t =   1.00 / 1 s, 0:00:00 left\n")
    assert "? left" in s.getvalue().split("\r")[1]  # no estimate at 0 %
    assert "[#########################]" in s.getvalue().split("\r")[-1]


def test_time_left_from_this_process_rate():
    s = io.StringIO()
    p = run_progress(10.0, stream=s)
    p.t0 -= 30.0  # a quarter done in 30 s: 90 s left
    p(2.5)
    assert s.getvalue() == "   25%  t =   2.50 / 10 s, 0:01:30 left\n"
    # a resumed sweep: the rate counts only the episodes run now
    s = io.StringIO()
    bar = sweep_progress(10, done=2, stream=s, every=0)
    bar.t0 -= 2.0  # 4 episodes in 2 s: 2 ep/s, 4 left: 2 s
    bar(6)
    line = s.getvalue().strip()
    assert line == "sweep  60%  6/10 episodes 2.00 ep/s, 0:00:02 left", line


def test_sweep_lines_by_interval_and_always_at_the_end():
    s = io.StringIO()
    bar = sweep_progress(10, stream=s)
    assert bar.every == 5.0
    bar(0, force=True)  # the first line, before any chunk ends
    for n in range(1, 10):
        bar(n)  # within 5 s: no line
    assert s.getvalue().count("\n") == 1
    assert "? left" in s.getvalue()
    bar(10)
    bar.finish()
    lines = s.getvalue().splitlines()
    assert len(lines) == 2 and lines[-1].startswith("sweep 100%  10/10 episodes")
    assert lines[-1].endswith(", 0:00:00 left")


def test_sweep_on_a_terminal_and_a_stopped_one():
    s = Tty()
    bar = sweep_progress(3, stream=s, every=math.inf)
    for n in range(1, 4):
        bar(n)
    bar.finish()
    assert s.getvalue().count("\r") == 4 and s.getvalue().endswith(" left\n")
    assert "100%  3/3 episodes" in s.getvalue().split("\r")[-1]
    s = Tty()
    bar = sweep_progress(3, stream=s)
    bar(1)
    bar.close()  # interrupted: the line ends, no 100 %
    assert s.getvalue().endswith("\n") and "100%" not in s.getvalue()
