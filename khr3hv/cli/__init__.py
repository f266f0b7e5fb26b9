"""The `khr3hv` command: each subcommand lives in its own module here
(khr3hv.cli.run, ...), which declares its HELP and DESCRIPTION, adds its
arguments with `register(parser)`, runs in `handle(args)` (an exit status)
and keeps heavy imports inside its handler so that
`khr3hv --help` stays fast (it imports no MuJoCo). What the commands check of
their files is khr3hv.cli.files.

Every error a command reports, argparse's included, is one line on stderr
starting `khr3hv CMD: error:`, and exits with status 2."""

from __future__ import annotations

import argparse
import contextlib
import errno
import importlib
import os
import sys
import warnings

from khr3hv.fields import did_you_mean

# modules that provide subcommands, one each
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


@contextlib.contextmanager
def printed(cmd: str, kinds: dict[type, str]):
    """The library's warnings of these categories printed as they come, one
    line each, `khr3hv CMD: PREFIX MESSAGE` (kinds: category -> prefix, e.g.
    "warning:" or ""); other warnings shown as before."""
    with warnings.catch_warnings():
        other = warnings.showwarning

        def show(message, category, *rest, **kw):
            for kind, prefix in kinds.items():
                if issubclass(category, kind):
                    line = " ".join(
                        filter(None, (f"khr3hv {cmd}:", prefix, str(message)))
                    )
                    print(line, file=sys.stderr)
                    return
            other(message, category, *rest, **kw)

        for kind in kinds:
            warnings.simplefilter("always", kind)
        warnings.showwarning = show
        yield


def command_name(module: str) -> str:
    """`khr3hv CMD`'s name for its module: khr3hv.cli.sweep_plot -> sweep-plot."""
    return module.rpartition(".")[2].replace("_", "-")


def build_parser() -> Parser:
    import khr3hv

    parser = Parser(
        prog="khr3hv",
        description="KHR-3HV biped on soft, uneven ground with FlexiForce feet.",
    )
    parser.add_argument("--version", action="version", version=khr3hv.__version__)
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMANDS:
        cmd = importlib.import_module(name)
        p = sub.add_parser(
            command_name(name), help=cmd.HELP, description=cmd.DESCRIPTION
        )
        cmd.register(p)
        p.set_defaults(func=cmd.handle)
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
