"""The physics share of closed-loop episodes, as scripts/bench_throughput.py
measures it (time inside Batch.step over the whole episode.run, building
included), without its other columns: quick to alternate between two
checkouts. table2 with the balance layer, 5 s, 2 threads; prints one JSON
line: "ground/episodes": [share, seconds outside Batch.step].

    .venv/bin/python scripts/experiments/physics_share.py
"""

import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parents[1]))  # scripts/: the benchmark
from bench_throughput import StepTimer  # noqa: E402

from khr3hv import controllers, episode  # noqa: E402


def main() -> None:
    cc = controllers.make_config("table2", {"balance": "imu"})
    episode.run(episode.EpisodeConfig(duration=0.1, controller_config=cc))  # warm
    out = {}
    for ground in ("smooth-hard", "non-smooth-hard"):
        for nsim in (16, 1):
            cfg = episode.EpisodeConfig(
                terrain=ground,
                duration=5.0,
                perturb_xy=0,
                perturb_yaw=0,
                controller_config=cc,
            )
            with StepTimer() as timer:
                t0 = time.perf_counter()
                episode.run(cfg, range(nsim), nthread=2)
                wall = time.perf_counter() - t0
            out[f"{ground}/{nsim}"] = [
                round(timer.spent / wall, 3),
                round(wall - timer.spent, 3),
            ]
    print(json.dumps(out))


if __name__ == "__main__":
    main()
