"""SIGINT and SIGTERM while a command runs: they unwind it (so temporary
files go) and it exits 128 + signum, even when a library in between wraps
or swallows the exception."""

from __future__ import annotations

import signal
import threading


class Interrupted(KeyboardInterrupt):
    """SIGINT or SIGTERM while a command runs; it exits 128 + signum."""

    def __init__(self, signum: int):
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


class Interrupts:
    """While active, SIGINT and SIGTERM raise Interrupted in the main thread,
    and the first signal's number stays in .signum however the exception
    surfaces: a library may wrap it in another error or swallow it (one
    raised in a __del__), so the exit code comes from .signum, not from the
    exception, and check() raises a swallowed one at the next safe point.
    After shield(), signals are only recorded, so cleanup runs to its end."""

    _current: Interrupts | None = None

    def __init__(self):
        self.signum: int | None = None
        self.shielded = False
        self._old: dict = {}

    def _handle(self, signum, frame):
        if self.signum is None:
            self.signum = signum
        if not self.shielded:
            raise Interrupted(signum)

    @property
    def code(self) -> int:
        return 128 + (self.signum or signal.SIGINT)

    def check(self) -> None:
        if self.signum is not None and not self.shielded:
            raise Interrupted(self.signum)

    def shield(self) -> None:
        self.shielded = True

    @classmethod
    def check_current(cls) -> None:
        if cls._current is not None:
            cls._current.check()

    @classmethod
    def shield_current(cls) -> None:
        if cls._current is not None:
            cls._current.shield()

    @classmethod
    def reinstall_current(cls) -> None:
        """Take SIGINT and SIGTERM back from a library that set its own
        (ray.init makes SIGTERM exit 15)."""
        cur = cls._current
        if cur is not None and threading.current_thread() is threading.main_thread():
            for s in (signal.SIGINT, signal.SIGTERM):
                signal.signal(s, cur._handle)

    def __enter__(self) -> Interrupts:
        # handlers can be set in the main thread only (in-process callers)
        if threading.current_thread() is threading.main_thread():
            for s in (signal.SIGINT, signal.SIGTERM):
                self._old[s] = signal.signal(s, self._handle)
        self._prev, Interrupts._current = Interrupts._current, self
        return self

    def __exit__(self, *exc) -> None:
        Interrupts._current = self._prev
        for s, h in self._old.items():
            signal.signal(s, signal.SIG_DFL if h is None else h)
