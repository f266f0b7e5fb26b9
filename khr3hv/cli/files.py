"""What the commands check of their input and output files, and how they
report a file they could not write: one line, `khr3hv CMD: error: ...`."""

from __future__ import annotations

import os
from pathlib import Path

from khr3hv.cli import error


def cannot_write(cmd: str, target: str, e: OSError) -> int:
    """error() for an OSError while writing `target` (e.g. a read-only file
    system): its reason and, where known, the file."""
    where = f" ({e.filename})" if e.filename else ""
    return error(cmd, f"cannot write {target}: {e.strerror or e}{where}")


def check_input(path: str, what: str, expected: str) -> None:
    """Refuse, with one short line, an input that is a directory or a binary
    file where a CSV is read (its header would be printed as garbage)."""
    p = Path(path)
    if p.is_dir():
        raise ValueError(f"{what} {path!r} is a directory: pass a {expected} file")
    if p.suffix.lower() != ".csv" and expected != "force/voltage CSV":
        return  # .npz, .rrd: their readers say what is wrong
    try:
        with open(p, "rb") as f:
            head = f.read(4096)
    except OSError:
        return  # the reader reports it
    bad = [head.find(b"\0")]
    try:
        head.decode("utf-8")
    except UnicodeDecodeError as e:
        if e.start < len(head) - 3:  # not a character cut by the 4096 bytes
            bad.append(e.start)
    bad = min((b for b in bad if b >= 0), default=-1)
    if bad >= 0:
        hint = (
            "; a recording is read with `khr3hv inspect`" if head[:3] == b"RRF" else ""
        )
        raise ValueError(
            f"{what} {path!r} is not a text file (byte {bad}): expected a "
            f"{expected}{hint}"
        )


def check_new(path: str | None, what: str, image: bool = False) -> None:
    """Refuse, before anything is written, an output file that exists or
    cannot be created (and for a plot, a suffix matplotlib cannot write)."""
    if not path:
        return
    if "\0" in path:
        raise ValueError(f"{what} {path!r}: a path must not contain a NUL byte")
    p = Path(path)
    if image:
        from matplotlib.backends.backend_agg import FigureCanvasAgg

        kinds = sorted(FigureCanvasAgg.get_supported_filetypes())
        ext = p.suffix.lower().lstrip(".")
        if ext and ext not in kinds:
            raise ValueError(
                f"{what} {path!r}: unknown image type {p.suffix!r}; allowed "
                f"suffixes: {', '.join('.' + k for k in kinds)}"
            )
    try:
        if p.exists() or p.is_symlink():
            raise FileExistsError(f"{what} {path!r} already exists; choose a new name")
        parent = p.parent
        if not parent.is_dir():
            why = "is a file" if parent.exists() else "does not exist"
            raise ValueError(f"{what} {path!r}: directory {str(parent)!r} {why}")
        if not os.access(parent, os.W_OK | os.X_OK):
            raise ValueError(
                f"{what} {path!r}: directory {str(parent)!r} is not writable"
            )
    except OSError as e:
        if isinstance(e, FileExistsError):
            raise
        raise ValueError(f"{what} {path!r}: {e.strerror}") from None


def write_all(writers, cmd: str) -> int | None:
    """Run (path, write) in order; on an OSError (or Ctrl-C, re-raised)
    remove the files written so far (all new: check_new checked) and return the
    error's exit status."""
    done = []
    try:
        for path, write in writers:
            write()
            done.append(path)
    except BaseException as e:
        if not isinstance(e, FileExistsError):
            done.append(path)  # possibly created, empty or partial, by write
        for d in done:
            Path(d).unlink(missing_ok=True)
        if not isinstance(e, OSError):
            raise
        where = e.filename or path
        return error(cmd, f"cannot write {where!r}: {e.strerror or e}; nothing written")
    return None
