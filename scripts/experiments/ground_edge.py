"""Falls near the ground's edge: `table2` + imu on the non-smooth-hard
ground made WIDTH [m] wide (y), for DURATION [s]; per fall, the torso's
y 1 s before it and its distance to the edge, then a tally. The walk turns
on the bumps, so on a ground narrower than its drift a "fall" can be a
walk off the edge (docs/experiments/balance.md, docs/terrains.md). Also
the standing walks' heading change at the end.

    .venv/bin/python scripts/experiments/ground_edge.py WIDTH DURATION FIRST:STOP

e.g. `0.6 40 0:40` (the width before) against `2.0 40 0:40`.
"""

import math
import sys

import numpy as np

from khr3hv import episode, paper, robot, terrains

NEAR = 0.1  # [m] a fall whose torso was this close to the edge 1 s before


def main() -> None:
    width, duration = float(sys.argv[1]), float(sys.argv[2])
    seeds = range(*map(int, sys.argv[3].split(":")))
    ground = paper.rough_ground(2.0)
    ground = terrains.replace(ground, extent=(ground.extent[0], width))
    cfg = episode.replace(
        paper.gait_config(ground, "table2", "imu", duration),
        controller_config={"balance": "imu", "n_steps": math.ceil(2.5 * duration)},
    )
    xy, heading = [], []

    def on_tick(tick):
        body = tick.batch.model.body(robot.TORSO_BODY).id
        xy.append(tick.batch.bind("xpos")[:, body, :2].copy())
        rot = tick.batch.bind("xmat")[:, body].reshape(-1, 3, 3)
        heading.append(np.degrees(np.arctan2(rot[:, 1, 0], rot[:, 0, 0])))

    r = episode.run(cfg, seeds=seeds, nthread=2, on_tick=on_tick)
    xy, m = np.array(xy), r.metrics
    half = width / 2
    print(f"ground {ground.extent[0]:g} x {width:g} m, {duration:g} s")
    near = 0
    for i, s in enumerate(r.seeds):
        if not m["fell"][i]:
            continue
        k = max(0, round(m["fall_time_s"][i] / cfg.adc.period) - 100)
        y = xy[k, i, 1]
        edge = half - abs(y - ground.center[1])
        near += edge < NEAR
        print(
            f"seed {s}: fell at {m['fall_time_s'][i]:.1f} s, torso 1 s before at "
            f"y {y:+.3f} m, {edge:.3f} m from the edge"
        )
    up = ~m["fell"]
    ymax = np.abs(xy[-1, up, 1]).max() if up.any() else math.nan
    turn = np.abs(heading[-1][up] - heading[0][up])
    print(
        f"falls {int(m['fell'].sum())}/{len(seeds)}, {near} of them within "
        f"{NEAR:g} m of the edge; standing at the end: |y| up to {ymax:.3f} m, "
        f"heading changed by {turn.mean():.1f} deg on average, up to "
        f"{turn.max():.1f} deg"
    )


if __name__ == "__main__":
    main()
