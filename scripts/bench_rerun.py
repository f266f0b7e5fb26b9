"""Cost of Rerun logging in `khr3hv run`: the same episode without any hook
and with Recorder + RerunLog writing an .rrd, alternated in one process;
prints the best times, their ratio, the median of the paired ratios, and the
time spent inside the RerunLog calls themselves (static geometry, batches).

    python scripts/bench_rerun.py [--duration 10] [--repeats 3]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

from khr3hv import episode, recording
from khr3hv.scenario import resolve


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--terrain", default="smooth-hard")
    args = ap.parse_args()
    sc = resolve(terrain=args.terrain, duration=args.duration)
    cfg = sc.config
    episode.run(episode.replace(cfg, duration=0.1))  # warm up imports
    plain, logged, inside = [], [], []

    class Timed(recording.RerunLog):
        spent = 0.0

        def _timed(self, f, *a):
            t0 = time.perf_counter()
            f(*a)
            Timed.spent += time.perf_counter() - t0

        def static(self, *a):
            self._timed(super().static, *a)

        def send(self, *a):
            self._timed(super().send, *a)

        def final(self, *a):
            self._timed(super().final, *a)

    with tempfile.TemporaryDirectory() as d:
        for i in range(args.repeats):
            t0 = time.perf_counter()
            episode.run(cfg, seeds=[sc.seed])
            plain.append(time.perf_counter() - t0)

            t0 = time.perf_counter()
            rec = recording.open_stream(path=Path(d) / f"r{i}.rrd")
            Timed.spent = 0.0
            log = Timed(rec, v_ref=cfg.controller_config.v_ref, scenario=sc.resolved)
            r = recording.Recorder(pads=cfg.pads, adc_lsb=cfg.adc.lsb, log=log)
            episode.run(cfg, seeds=[sc.seed], on_tick=r)
            r.finish()
            rec.flush()
            logged.append(time.perf_counter() - t0)
            inside.append(Timed.spent)
            size = (Path(d) / f"r{i}.rrd").stat().st_size
    a, b = min(plain), min(logged)
    print(
        f"{args.terrain}, table2, {args.duration:g} s simulated, best of {args.repeats}"
    )
    print(
        f"  without Rerun: {a:.3f} s   with Rerun: {b:.3f} s   "
        f"ratio {b / a:.2f} (logging adds {100 * (b / a - 1):.0f} %)"
    )
    ratios = [y / x for x, y in zip(plain, logged, strict=True)]
    print(f"  median of paired ratios: {statistics.median(ratios):.2f}")
    print(
        f"  inside RerunLog (geometry + batches): {min(inside):.3f} s "
        f"= {100 * min(inside) / a:.1f} % of the run"
    )
    print(f"  recording: {size / 1e6:.2f} MB")


if __name__ == "__main__":
    main()
