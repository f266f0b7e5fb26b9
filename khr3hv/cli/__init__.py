"""The `khr3hv` command: each subcommand lives in its own module, which adds
itself to the parser with `register(subparsers)` and keeps heavy imports inside
its handler so that `khr3hv --help` stays fast.

Every error a command reports, argparse's included, is one line on stderr
starting `khr3hv CMD: error:`, and exits with status 2."""

from __future__ import annotations

import argparse
import difflib
import errno
import importlib
import os
import sys
from pathlib import Path

# modules that provide subcommands
COMMANDS: tuple[str, ...] = (
    "khr3hv.cli.sweep",
    "khr3hv.cli.sweep_plot",
    "khr3hv.cli.run",
    "khr3hv.cli.inspect",
    "khr3hv.cli.view",
    "khr3hv.cli.record",
    "khr3hv.cli.analyze",
    "khr3hv.cli.fit",
    "khr3hv.cli.reproduce",
    "khr3hv.cli.list",
)


def error(cmd: str, msg: str) -> int:
    """Print `khr3hv CMD: error: MSG` to stderr; the exit status 2."""
    print(f"{' '.join(filter(None, ('khr3hv', cmd)))}: error: {msg}", file=sys.stderr)
    return 2


def cannot_write(cmd: str, target: str, e: OSError) -> int:
    """error() for an OSError while writing `target` (e.g. a read-only file
    system): its reason and, where known, the file."""
    where = f" ({e.filename})" if e.filename else ""
    return error(cmd, f"cannot write {target}: {e.strerror or e}{where}")


def did_you_mean(word: str, choices) -> str:
    """ " (did you mean 'x'?)" for a near miss among choices, else ""."""
    close = difflib.get_close_matches(str(word), [str(c) for c in choices], n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


# -- what a command checks of its input and output files ---------------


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


class Parser(argparse.ArgumentParser):
    """argparse with a suggestion for a mistyped choice or option; its
    subcommand parsers are of this class too (prog "khr3hv CMD")."""

    def _check_value(self, action, value):
        if action.choices is not None and value not in action.choices:
            choices = ", ".join(map(repr, action.choices))
            raise argparse.ArgumentError(
                action,
                f"invalid choice: {value!r}{did_you_mean(value, action.choices)}"
                f"; choose from {choices}",
            )

    def unknown_options(self, extra: list[str]) -> None:
        """Exit with an error naming the first unrecognized argument."""
        opts = [s for a in self._actions for s in a.option_strings]
        first = extra[0]
        hint = did_you_mean(first.split("=", 1)[0], opts) if first[:1] == "-" else ""
        self.error(f"unrecognized arguments: {' '.join(extra)}{hint}")


def build_parser() -> Parser:
    import khr3hv

    parser = Parser(
        prog="khr3hv",
        description="KHR-3HV biped on soft, uneven ground with FlexiForce feet.",
    )
    parser.add_argument("--version", action="version", version=khr3hv.__version__)
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMANDS:
        importlib.import_module(name).register(sub)
    parser.commands = sub.choices  # name -> its parser, for its errors
    return parser


def _quiet_stdout() -> None:
    """Point stdout at /dev/null: its reader is gone (or the device is full),
    and the interpreter's own flush at exit must not fail again."""
    try:
        fd = os.open(os.devnull, os.O_WRONLY)
        os.dup2(fd, sys.stdout.fileno())
        os.close(fd)
    except (OSError, ValueError):
        pass


def _bad_gl(e: RuntimeError, cmd: str) -> int:
    """One line for MuJoCo's refusal of a MUJOCO_GL value at import."""
    if "MUJOCO_GL" not in str(e):
        raise e
    return error(cmd, f"{e} (allowed: glfw, egl, glx, osmesa, disable; or unset it)")


def main(argv: list[str] | None = None) -> int:
    # Rerun's own log lines (ANSI-coloured, after the command's one-line
    # report of the same fault) only when asked for with RUST_LOG
    os.environ.setdefault("RUST_LOG", "off")
    try:
        parser = build_parser()
    except RuntimeError as e:
        words = sys.argv[1:] if argv is None else argv
        return _bad_gl(e, next((a for a in words if a[:1] != "-"), ""))
    args, extra = parser.parse_known_args(argv)
    if extra:
        # reported by the command's parser, so the prefix names the command
        parser.commands[args.command].unknown_options(extra)
    try:
        code = int(args.func(args) or 0)
        sys.stdout.flush()  # a full device is found here, not at exit
        return code
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except RuntimeError as e:
        return _bad_gl(e, args.command)
    except BrokenPipeError:
        # `khr3hv ... | head -1`: the reader has what it wanted; every file
        # the command writes was complete before it printed
        _quiet_stdout()
        return 141  # 128 + SIGPIPE, as a shell pipeline expects
    except OSError as e:
        if e.errno not in (errno.ENOSPC, errno.EIO, errno.EDQUOT):
            raise
        _quiet_stdout()
        return error(args.command, f"cannot write standard output: {e.strerror}")
