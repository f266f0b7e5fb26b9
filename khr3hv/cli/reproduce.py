"""`khr3hv reproduce [--out DIR] [--quick]`: the paper's figure analogues and
a report of its claims beside the measured values (khr3hv.paper)."""

from __future__ import annotations

import os
import shutil
import sys
import time
from pathlib import Path

from khr3hv.cli import error
from khr3hv.cli.files import cannot_write

# what a finished reproduction holds: only such a directory is replaced
OUTPUTS = ("report.md", "analyzer_log_synthetic.csv", "sim_trace.npz")


HELP = "the paper's figures and claims, simulated (about 12 min; --quick 1)"
DESCRIPTION = (
    "Simulate the paper's Figs. 3, 4, 5 and 6(f), the fall rate "
    "against roughness, and write DIR/report.md: every claim of the paper "
    "beside the value measured here."
)


def register(p) -> None:
    """Add the command's arguments to its parser, p."""
    p.add_argument(
        "--out", metavar="DIR", help="output directory (default runs/paper[-quick])"
    )
    p.add_argument(
        "--quick",
        action="store_true",
        help="a small size for a first look and CI (its numbers say little)",
    )
    p.add_argument(
        "--threads", type=int, default=0, help="simulation threads (0: all cores)"
    )
    p.add_argument(
        "--force", action="store_true", help="replace an earlier reproduction in DIR"
    )
    p.add_argument(
        "--controller",
        action="append",
        default=[],
        metavar="NAME",
        help="also compare this installed controller (`khr3hv list`) in the fall "
        "rate against roughness; repeatable",
    )


def _check_out(out: Path, force: bool) -> None:
    from khr3hv.scenario import check_out_path

    check_out_path(out)  # a NUL byte, a parent we cannot create it in
    if out.is_symlink():
        raise ValueError(f"--out {str(out)!r} is a symbolic link: name a directory")
    if out.exists():
        if not force:
            raise ValueError(
                f"--out {str(out)!r} exists: pass a new DIR, or --force to replace "
                "an earlier reproduction"
            )
        from khr3hv.paper import FIGURES

        known = {*OUTPUTS, *FIGURES}
        if not out.is_dir() or not (out / "report.md").is_file():
            raise ValueError(
                f"--out {str(out)!r} is not an earlier reproduction (no report.md): "
                "--force replaces only that"
            )
        foreign = sorted(p.name for p in out.iterdir() if p.name not in known)
        if foreign:
            raise ValueError(
                f"--out {str(out)!r} holds files a reproduction does not write "
                f"({', '.join(foreign[:3])}): refusing to replace it"
            )


def handle(args) -> int:
    from khr3hv import paper
    from khr3hv.progress import Progress

    label = "quick" if args.quick else "default"
    out = Path(args.out or ("runs/paper-quick" if args.quick else "runs/paper"))
    if args.threads < 0:
        return error(
            "reproduce",
            f"--threads = {args.threads} is out of range: must be an integer >= 0",
        )
    from khr3hv import controllers

    extra = list(
        dict.fromkeys(c for c in args.controller if c not in paper.CONTROLLERS)
    )
    for name in extra:
        if name not in controllers.names():
            return error(
                "reproduce", f"--controller {name!r}: {controllers.why_not(name)}"
            )
    compared = (*paper.CONTROLLERS, *extra)
    try:
        _check_out(out, args.force)
        out.parent.mkdir(parents=True, exist_ok=True)
    except ValueError as e:
        return error("reproduce", str(e))
    except OSError as e:
        return cannot_write("reproduce", str(out), e)
    size = paper.SIZES[label]
    tmp = out.with_name(f".{out.name}.partial-{os.getpid()}")
    command = "khr3hv reproduce" + (" --quick" if args.quick else "")
    command += "".join(f" --controller {c}" for c in extra)
    print(
        f"khr3hv reproduce ({label}): {size.seconds_with(compared) / 60:.0f} simulated "
        f"episode-minutes -> {out}",
        file=sys.stderr,
    )
    prog = Progress(
        size.seconds_with(compared),
        lambda p: f"{p.done:6.0f} / {p.total:.0f} episode-s",
        every=10.0,
        prefix="  ",
    )
    t0 = time.monotonic()
    try:
        tmp.mkdir()
        r = paper.reproduce(
            tmp,
            size,
            nthread=args.threads,
            progress=prog,
            stage=lambda s: print(f"  {s}", file=sys.stderr, flush=True),
            controllers=compared,
        )
        prog.finish()
        text = paper.report(r, size, label, command, time.monotonic() - t0)
        (tmp / "report.md").write_text(text, encoding="utf-8")
        if out.exists():  # checked above: an earlier reproduction
            old = out.with_name(f".{out.name}.old-{os.getpid()}")
            out.rename(old)
            tmp.rename(out)
            shutil.rmtree(old)
        else:
            tmp.rename(out)
    except BaseException as e:
        prog.close()
        shutil.rmtree(tmp, ignore_errors=True)
        if isinstance(e, OSError):
            return cannot_write("reproduce", str(out), e)
        raise
    print(text)
    print(f"wrote {out}/: {', '.join(sorted(p.name for p in out.iterdir()))}")
    return 0
