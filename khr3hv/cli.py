"""The `khr3hv` command: each subcommand lives in its own module, which adds
itself to the parser with `register(subparsers)` and keeps heavy imports inside
its handler so that `khr3hv --help` stays fast."""

from __future__ import annotations

import argparse
import importlib
import sys

# modules that provide subcommands
COMMANDS: tuple[str, ...] = (
    "khr3hv.sweep",
    "khr3hv.scenario",
    "khr3hv.inspect_cmd",
    "khr3hv.view_cmd",
    "khr3hv.analyzer_cmd",
)


def build_parser() -> argparse.ArgumentParser:
    import khr3hv

    parser = argparse.ArgumentParser(
        prog="khr3hv",
        description="KHR-3HV biped on soft, uneven ground with FlexiForce feet.",
    )
    parser.add_argument("--version", action="version", version=khr3hv.__version__)
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMANDS:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
