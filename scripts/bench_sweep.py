"""Episodes/s of a sweep chunk run in one Batch on threads vs a sequential
loop of single-episode runs of the same episodes, side by side.

    python scripts/bench_sweep.py [--episodes 8] [--duration 2] [--threads 0]

Both sides run the same planned episodes (a stiffness grid on rough soft
ground); the script checks that their metrics agree before printing.
"""

from __future__ import annotations

import argparse
import math
import os
import time
import tomllib

from khr3hv import episode, sweep

SPEC = """
episodes_per_point = {per}
chunk_size = {n}
[base]
terrain = "{terrain}"
run.duration = {duration}
[grid]
terrain.stiffness = [5e3, 1e5]
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--episodes", type=int, default=8, help="even number >= 2")
    ap.add_argument("--duration", type=float, default=2.0, help="simulated s")
    ap.add_argument("--threads", type=int, default=0, help="0: all cores")
    ap.add_argument("--terrain", default="non-smooth-soft")
    a = ap.parse_args()
    if a.episodes < 2 or a.episodes % 2:
        ap.error(f"--episodes = {a.episodes}: must be an even number >= 2")
    threads = a.threads or os.cpu_count() or 1
    text = SPEC.format(
        per=a.episodes // 2, n=a.episodes, duration=a.duration, terrain=a.terrain
    )
    p = sweep.plan(tomllib.loads(text))
    eps = p.chunk(0)

    t0 = time.perf_counter()
    batch = sweep.run_chunk(eps, threads=threads)
    t_batch = time.perf_counter() - t0

    t0 = time.perf_counter()
    single = [episode.run(e.config, [e.seed], nthread=1).per_episode()[0] for e in eps]
    t_seq = time.perf_counter() - t0

    for n, row in enumerate(single):
        for m, _ in sweep.METRICS:
            x, y = batch[m][n], row[m]
            if not (x == y or (math.isnan(x) and math.isnan(y))):
                raise SystemExit(f"batch and single runs differ: episode {n}, {m}")
    n = len(eps)
    sim = n * a.duration
    print(f"{n} episodes x {a.duration:g} s on {a.terrain!r}, {threads} thread(s),")
    print(f"{os.cpu_count()} cores; wall time includes building the models")
    print(
        f"batch ({threads} threads): {t_batch:7.2f} s  {n / t_batch:6.2f} ep/s  "
        f"{sim / t_batch:6.2f} x real time"
    )
    print(
        f"sequential single runs:   {t_seq:7.2f} s  {n / t_seq:6.2f} ep/s  "
        f"{sim / t_seq:6.2f} x real time"
    )
    print(f"batch / sequential: {t_seq / t_batch:.2f}x episodes/s")


if __name__ == "__main__":
    main()
