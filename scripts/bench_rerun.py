"""Cost of a run's outputs (the Rerun recording and the figures) and of its
start-up: `khr3hv run` as a user runs it, each variant a fresh process,
the variants alternated so that a drift of the machine's speed hits all.

- default run (recording + figures) against `--no-rerun --no-plots`, both
  `--duration` s simulated: the outputs' cost (target <= 1.25);
- the same pair at 0.01 s simulated: the start-up (imports, model build,
  the plugin, the outputs' fixed cost), and its share of the full run.

Prints the median and best of `--repeats` runs, the median time inside
the simulation loop (summary.json's `wall_time_s`: the outputs' children
share the cores with it) and the rest of the process's time (start-up,
and with the outputs the figures drawn after the last tick), and the
median of the paired ratios.

    python scripts/bench_rerun.py [--duration 10] [--repeats 5] [--terrain smooth-hard]
"""

from __future__ import annotations

import argparse
import json
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def khr3hv() -> list[str]:
    exe = Path(sys.executable).parent / "khr3hv"
    return [str(exe)] if exe.exists() else [shutil.which("khr3hv") or "khr3hv"]


def timed(args: list[str], out: Path) -> tuple[float, float]:
    """(the process's wall time, the simulation loop's) [s]"""
    t0 = time.perf_counter()
    subprocess.run(
        [*khr3hv(), "run", *args, "--quiet", "--force", "--out", str(out)],
        check=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    wall = time.perf_counter() - t0
    return wall, json.loads((out / "summary.json").read_text())["wall_time_s"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--terrain", default="smooth-hard")
    a = ap.parse_args()
    plain = ["--no-rerun", "--no-plots"]
    variants = {
        "full run": [],
        "full run, no outputs": plain,
        "start-up": ["--duration", "0.01"],
        "start-up, no outputs": ["--duration", "0.01", *plain],
    }
    times: dict[str, list[float]] = {k: [] for k in variants}
    sims: dict[str, list[float]] = {k: [] for k in variants}
    with tempfile.TemporaryDirectory() as d:
        for _ in range(a.repeats):
            for name, extra in variants.items():
                args = ["--terrain", a.terrain, "--duration", str(a.duration), *extra]
                wall, sim = timed(args, Path(d) / "run")
                times[name].append(wall)
                sims[name].append(sim)
    print(
        f"`khr3hv run`, {a.terrain}, table2, {a.duration:g} s simulated, "
        f"{a.repeats} alternated runs of each"
    )
    print("| variant | median s | best s | simulation loop s | the rest s |")
    print("|---|---|---|---|---|")
    for name, ts in times.items():
        rest = [t - s for t, s in zip(ts, sims[name], strict=True)]
        print(
            f"| {name} | {statistics.median(ts):.2f} | {min(ts):.2f} "
            f"| {statistics.median(sims[name]):.2f} | {statistics.median(rest):.2f} |"
        )

    def paired(x: str, y: str) -> float:
        return statistics.median(p / q for p, q in zip(times[x], times[y], strict=True))

    outputs = paired("full run", "full run, no outputs")
    print(
        f"outputs: full run / no outputs {outputs:.2f}"
        " (median of paired ratios; target <= 1.25)"
    )
    print(
        f"start-up / full run: {paired('start-up', 'full run'):.2f} with outputs, "
        f"{paired('start-up, no outputs', 'full run, no outputs'):.2f} without"
    )


if __name__ == "__main__":
    main()
