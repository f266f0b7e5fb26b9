"""Progress of a long command on stderr: the work done out of a total, with
the wall-clock time left. On a terminal it is one line redrawn with \\r
behind a bar; otherwise a line at each quarter of the work (or, with
`every`, at most one per `every` seconds), and finish() always ends with
the 100 % line. `khr3hv run` counts simulated seconds, `khr3hv sweep`
episodes."""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable

BAR = 25  # characters of the bar at 100 %


def hms(seconds: float) -> str:
    """H:MM:SS of a duration (time left in progress lines)."""
    s = max(0, round(seconds))
    return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}"


class Progress:
    """Progress towards `total` from `done` (a resumed sweep starts past 0).
    describe(self) words the amount done ("t = 2.50 / 10 s"); the time left
    is estimated from this process's own rate."""

    def __init__(
        self,
        total: float,
        describe: Callable[[Progress], str],
        *,
        done: float = 0.0,
        stream=None,
        tty: bool | None = None,
        every: float | None = None,
        prefix: str = "  ",
    ):
        self.total, self.done, self.start = total, done, done
        self.describe, self.every, self.prefix = describe, every, prefix
        self.stream = stream or sys.stderr
        if tty is None:
            tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.tty = tty
        self.t0 = time.monotonic()
        self._last_pct = self._last_quarter = -1
        self._last_line = -math.inf

    @property
    def fraction(self) -> float:
        return min(1.0, (self.done + 1e-9) / self.total) if self.total > 0 else 1.0

    @property
    def rate(self) -> float:
        """Work per wall-clock second in this process (0 before any)."""
        dt = time.monotonic() - self.t0
        n = self.done - self.start
        return n / dt if dt > 0 and n > 0 else 0.0

    def left(self) -> str:
        if self.fraction >= 1.0:
            return "0:00:00 left"
        rate = self.rate
        # too early for an estimate: nothing done, or under 1 % of it
        if not rate or (self.done - self.start) < 0.01 * self.total:
            return "? left"
        return f"{hms((self.total - self.done) / rate)} left"

    def line(self) -> str:
        return f"{int(self.fraction * 100):3d}%  {self.describe(self)}, {self.left()}"

    def __call__(self, done: float, force: bool = False) -> None:
        """The amount done is now `done`."""
        self.done = done
        if self.tty:
            pct = int(self.fraction * 100)
            if pct != self._last_pct or force:
                self._last_pct = pct
                bar = "#" * (pct * BAR // 100)
                self.stream.write(f"\r{self.prefix}[{bar:<{BAR}}] {self.line()}")
                self.stream.flush()
            return
        now = time.monotonic()
        if self.every is None:
            q = int(self.fraction * 4)  # 25, 50, 75 %; finish() writes 100 %
            due = q != self._last_quarter and 0 < q < 4
            self._last_quarter = q if due else self._last_quarter
        else:
            due = now - self._last_line >= self.every and self.fraction < 1.0
        if due or force:
            self._last_line = now
            print(f"{self.prefix}{self.line()}", file=self.stream, flush=True)

    def close(self) -> None:
        """Stopped before the end: end the redrawn line on a terminal."""
        if self.tty:
            self.stream.write("\n")
            self.stream.flush()

    def finish(self) -> None:
        """The work is done: show 100 % (the last update may fall short of
        it, by a control period for a run)."""
        self.done = max(self.done, self.total)
        if self.tty:
            self.stream.write(f"\r{self.prefix}[{'#' * BAR}] {self.line()}\n")
        else:
            print(f"{self.prefix}{self.line()}", file=self.stream)
        self.stream.flush()


def run_progress(duration: float, **kw) -> Progress:
    """A run's progress: simulated seconds out of the episode's duration."""
    return Progress(duration, lambda p: f"t = {p.done:6.2f} / {p.total:g} s", **kw)


def sweep_progress(total: int, done: int = 0, **kw) -> Progress:
    """A sweep's progress: episodes, and episodes per second of this run;
    a line every 5 s off a terminal."""
    kw.setdefault("every", 5.0)
    return Progress(
        total,
        lambda p: f"{int(p.done)}/{p.total} episodes {p.rate:.2f} ep/s",
        done=done,
        prefix="sweep ",
        **kw,
    )
