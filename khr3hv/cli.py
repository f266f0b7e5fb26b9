"""The `khr3hv` command: each subcommand lives in its own module, which adds
itself to the parser with `register(subparsers)` and keeps heavy imports inside
its handler so that `khr3hv --help` stays fast.

Every error a command reports, argparse's included, is one line on stderr
starting `khr3hv CMD: error:`, and exits with status 2."""

from __future__ import annotations

import argparse
import difflib
import importlib
import sys

# modules that provide subcommands
COMMANDS: tuple[str, ...] = (
    "khr3hv.sweep_cmd",
    "khr3hv.run_cmd",
    "khr3hv.inspect_cmd",
    "khr3hv.view_cmd",
    "khr3hv.analyzer_cmd",
)


def error(cmd: str, msg: str) -> int:
    """Print `khr3hv CMD: error: MSG` to stderr; the exit status 2."""
    print(f"khr3hv {cmd}: error: {msg}", file=sys.stderr)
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


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args, extra = parser.parse_known_args(argv)
    if extra:
        # reported by the command's parser, so the prefix names the command
        parser.commands[args.command].unknown_options(extra)
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
