"""A run's outputs, the Rerun recording and the figures, written by child
processes while the simulation runs.

Importing Rerun and matplotlib, the log's static geometry, each tick's
contact forces and drawing the figures cost about as much as a 10 s
simulation itself; in child processes they use the other core instead of
the simulation's. The simulation's process only buffers each tick
(ticks.Recorder) and hands the batches to a thread that sends them on.

Two children, each forked with this process's imports (MuJoCo, numpy, the
plugin): `recording` writes the Rerun log; `figures` imports matplotlib
and lays out feet.png and legs_x.png while the simulation runs
(plots.prepare) and draws them when it ends, beside the other's last
batches and flush. The figures child starts its
import once the recording child has opened the log (two busy children
beside the simulation would take a third of its core), and the recording
child keeps pandas out (pyarrow would import it to check Rerun's lists:
0.2-0.3 s of CPU). A process that has imported Rerun already runs Rerun's
threads, which a fork must not copy: `available()` is then false and the
caller writes the outputs itself (`scenario.execute` does).
"""

from __future__ import annotations

import gc
import multiprocessing
import multiprocessing.connection
import pickle
import queue
import signal
import sys
import threading
from pathlib import Path
from typing import Any

from khr3hv.plots import FILES, PLOTTED

# Rerun's flush takes seconds: this many is no limit (a file is written whole)
NO_TIMEOUT = 1e38


class OutputError(RuntimeError):
    """A child process writing the outputs died before it answered."""


def available() -> bool:
    """Whether outputs can be written by forked children here: fork exists
    (POSIX) and Rerun has not been imported in this process."""
    return "fork" in multiprocessing.get_all_start_methods() and (
        "rerun" not in sys.modules
    )


class Background:
    """The children: open() the recording, `log` as the Recorder's log, then
    finish() (the figures, the flush) and close() (always; stops them).

    An error in a child (a file it cannot write, a viewer it cannot reach)
    is raised by finish(), in this process, as the child raised it."""

    def __init__(self, *, rerun: bool, plots: bool):
        self.rerun, self.plots = rerun, plots
        self._workers: dict[str, _Worker] = {}
        # the figures child imports matplotlib once the recording child has
        # imported Rerun and opened the log: three busy processes on two
        # cores take the simulation's core from it a third of the time
        ready = None
        if rerun and plots:
            ready = multiprocessing.get_context("fork").Pipe(duplex=False)
        try:
            for name, wanted in (("recording", rerun), ("figures", plots)):
                if wanted:
                    # a child closes the parent's ends it inherited: the
                    # parent's exit then ends its reads
                    ends = [w._conn for w in self._workers.values()]
                    self._workers[name] = _Worker(
                        figures=name == "figures", ready=ready, inherited=ends
                    )
        except BaseException:  # no half-started set: the caller writes them
            self.close()
            raise
        finally:  # the children hold their ends
            for end in ready or ():
                end.close()
        self.log: _LogProxy | None = None

    def open(self, *, stream: dict[str, Any], log: dict[str, Any]) -> None:
        """Open the recording: recording.log.open_stream(**stream) and a
        recording.log.RerunLog(rec, **log) over it, in the recording child."""
        w = self._workers["recording"]
        w.put(("open", stream, log))
        self.log = _LogProxy(w)

    def finish(
        self,
        a: dict | None,
        out_dir: Path,
        *,
        plot_kw: dict,
        flush_timeout: float = NO_TIMEOUT,
    ) -> tuple[list[Path], list[str]]:
        """Draw the figures of the tick arrays `a` into out_dir
        (plots.plot_run's keywords plot_kw) and flush the recording (a viewer
        waited for at most flush_timeout s; a file: all of it): (figure
        paths, warnings)."""
        jobs = {name: () for name in self._workers}
        if self.plots:
            jobs["figures"] = FILES
        if a is not None:
            a = {k: a[k] for k in PLOTTED}  # what the figures draw
        for name, w in self._workers.items():
            job = (a, out_dir, plot_kw, jobs[name]) if jobs[name] else None
            w.put(("finish", job, flush_timeout))
        paths: list[Path] = []
        warnings: list[str] = []
        errors = []
        for w in self._workers.values():  # all of them, then the first error
            try:
                p, warn = w.result()
            except BaseException as e:
                errors.append(e)
                continue
            paths += p
            warnings += warn
        if errors:
            raise errors[0]
        return sorted(paths, key=lambda p: FILES.index(p.name)), warnings

    def close(self) -> None:
        """Stop the children that still run (after an error or interrupt)."""
        for w in self._workers.values():
            w.close()


class _Worker:
    """One forked child and the thread that sends it messages in order: the
    caller never waits for the pipe."""

    def __init__(self, *, figures: bool, ready=None, inherited=()):
        ctx = multiprocessing.get_context("fork")
        self._conn, child = ctx.Pipe()
        self._proc = ctx.Process(
            target=_serve,
            args=(child, figures, ready, [self._conn, *inherited]),
            name="khr3hv-outputs",
            daemon=True,
        )
        self._proc.start()
        child.close()
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self._sent: BaseException | None = None
        self._thread = threading.Thread(target=self._send, daemon=True)
        self._thread.start()

    def put(self, msg: tuple) -> None:
        self._queue.put(msg)

    def _send(self) -> None:
        while (msg := self._queue.get()) is not None:
            try:
                self._conn.send(msg)
            except (OSError, ValueError) as e:  # the child is gone
                self._sent = e
                return
            if msg[0] == "finish":
                return

    def result(self) -> tuple[list[Path], list[str]]:
        self._thread.join()
        try:
            reply = self._conn.recv()
        except (EOFError, OSError):
            self._proc.join()
            raise OutputError(
                "the process writing the recording and figures died "
                f"(exit code {self._proc.exitcode})"
            ) from None
        self._proc.join()
        if reply[0] == "error":
            raise reply[1]
        return reply[1], reply[2]

    def close(self) -> None:
        self._queue.put(None)
        if self._proc.is_alive():
            self._proc.terminate()
        self._proc.join()
        self._conn.close()


class _LogProxy:
    """recording.log.RerunLog's calls, sent to the recording child."""

    def __init__(self, worker: _Worker):
        self._worker = worker

    def static(self, model) -> None:
        self._worker.put(("log", "static", (model,)))

    def send(self, arrays) -> None:
        self._worker.put(("log", "send", (arrays,)))

    def contacts(self, times, states) -> None:
        self._worker.put(("log", "contacts", (times, states)))

    def final(self, t, torso_pos) -> None:
        self._worker.put(("log", "final", (t, torso_pos)))


class _NoPandas:
    """Makes pandas unimportable in the recording child. pyarrow imports it
    (0.2-0.3 s of CPU on the core the simulation shares) the first time
    Rerun converts a Python list, only to check whether that list is a
    pandas object; the log never holds one. Raising ImportError here (not
    a None in sys.modules, which Cython's import returns as the module)
    is what pyarrow treats as pandas not installed."""

    def find_spec(self, name, path=None, target=None):
        if name == "pandas" or name.startswith("pandas."):
            raise ModuleNotFoundError(f"No module named {name!r} here", name=name)
        return None


def _serve(conn, figures: bool, ready, parent_ends) -> None:
    """A child's loop. `ready`, a pipe (reader, writer) or None: the
    recording child closes the writer once its log is open (or cannot be);
    the figures child waits for the reader's end of file before its import,
    or for a message from the parent (finish(), or the parent gone).
    `parent_ends`: the parent's ends of the children's pipes, inherited
    with the fork and closed here, so that a read sees the parent go."""
    # the parent handles Ctrl-C and ends this process; failures are sent to
    # it, not printed here
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    for end in parent_ends:
        end.close()
    reader = writer = None
    if ready is not None:  # each child keeps the end it uses
        reader, writer = ready
        (writer if figures else reader).close()
    if not figures:
        sys.meta_path.insert(0, _NoPandas())
    error: BaseException | None = None
    rec = log = prepared = None
    # no cyclic collection during the imports (a fifth to a quarter of
    # their CPU: each pass walks the parent's objects too); then what is
    # there stays out of later passes
    gc.disable()
    try:  # the imports, while the parent builds the model
        if not figures:
            from khr3hv.recording.log import RerunLog, open_stream
        else:
            if reader is not None:
                multiprocessing.connection.wait([conn, reader])
                reader.close()
            from khr3hv import plots

            prepared = plots.prepare()
    except BaseException as e:
        error = e
    finally:
        gc.freeze()
        gc.enable()
    if error is not None and writer is not None and not figures:
        writer.close()  # no log will be opened
    while True:
        try:
            msg = conn.recv()
        except EOFError:  # the parent is gone
            return
        if msg[0] == "finish":
            conn.send(_finish(error, rec, msg[1], msg[2], prepared))
            return
        if error is not None:
            continue  # reported at finish
        try:
            if msg[0] == "open":
                try:
                    rec = open_stream(**msg[1])
                    log = RerunLog(rec, **msg[2])
                finally:
                    if writer is not None:
                        writer.close()
            else:
                getattr(log, msg[1])(*msg[2])
        except BaseException as e:
            error = e


def _finish(error, rec, job, flush_timeout, prepared=None) -> tuple:
    warnings: list[str] = []
    paths: list[Path] = []
    if error is None:
        try:
            if job is not None:
                from khr3hv import plots

                a, out_dir, kw, only = job
                paths = plots.plot_run(a, out_dir, **kw, only=only, prepared=prepared)
            if rec is not None:
                # an unreachable viewer must not hang the run; the file is local
                try:
                    rec.flush(timeout_sec=flush_timeout)
                except RuntimeError as e:
                    warnings.append(f"viewer: {e}")
                rec.disconnect()
        except BaseException as e:
            error = e
    if error is None:
        return ("done", paths, warnings)
    try:
        pickle.dumps(error)
    except Exception:
        error = RuntimeError(f"{type(error).__name__}: {error}")
    return ("error", error)
