"""The walk's heading drift: `table2` + imu on a preset, 20 s, 5 mV ADC
noise (paper.gait_config); falls, episodes under 0.02 m/s, speed, and the
torso's heading change |yaw| over the episode (standing episodes). With
--split, per gait phase its share of the time and of the heading's
changes, and per seed where the heading changed (single or double
support) and how much each foot turned while it carried more than 2 N
(docs/experiments/balance.md).

    .venv/bin/python scripts/experiments/heading_drift.py PRESET FIRST:STOP \\
        ['{"controller": "overrides"}'] [--split]
"""

import json
import sys
import time

import numpy as np

from khr3hv import controllers, episode, paper, robot

DURATION = 20.0
LOADED = 2.0  # [N] a foot carries weight


def yaw(q: np.ndarray) -> np.ndarray:
    """Yaw [rad] of unit quaternions (..., 4) wxyz."""
    w, x, y, z = np.moveaxis(q, -1, 0)
    return np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def main() -> None:
    args = [a for a in sys.argv[1:] if a != "--split"]
    split = "--split" in sys.argv
    name, span = args[:2]
    seeds = list(range(*map(int, span.split(":"))))
    over = {"balance": "imu", **(json.loads(args[2]) if len(args) > 2 else {})}
    cfg = episode.replace(
        paper.gait_config(name, "table2", "imu", DURATION), controller_config=over
    )
    ids, yaws, forces, phases = None, [], [], []

    def hook(tick):
        nonlocal ids
        if ids is None:
            m = tick.batch.model
            ids = [m.body(robot.TORSO_BODY).id]
            ids += [m.body(robot.FOOT_BODIES[s]).id for s in robot.SIDES]
        yaws.append(yaw(tick.batch.bind("xquat")[:, ids]))  # torso, left, right
        forces.append(tick.f_press.copy())
        phases.append(tick.controller["phase"].copy())

    t0 = time.time()
    m = episode.run(cfg, seeds=seeds, on_tick=hook, nthread=2).metrics
    y = np.unwrap(np.stack(yaws), axis=0)  # (ticks, nsim, 3)
    f = np.stack(forces)  # (ticks, nsim, 2)
    up = ~m["fell"]
    v = m["distance_m"] / DURATION
    turn = np.degrees(np.abs(y[-1, :, 0] - y[0, :, 0]))
    s = np.array(seeds)
    print(
        f"{name} {over}: falls {int(m['fell'].sum())}/{len(s)} {s[~up].tolist()}, "
        f"slow {s[(v < 0.02) & up].tolist()}, speed {v.min():.4f} / {v.mean():.4f} "
        f"m/s, |yaw| {turn[up].mean():.1f} mean, {turn[up].max():.1f} max deg "
        f"({time.time() - t0:.0f} s)"
    )
    if not split:
        return
    dy_all = np.degrees(np.diff(y[:, up, 0], axis=0))
    ph = np.stack(phases)[:-1][:, up]
    total = np.abs(dy_all).sum()
    for code, phase in enumerate(controllers.PHASES):
        inside = ph == code
        if inside.any():
            net = np.abs(np.where(inside, dy_all, 0.0).sum(0)).mean()
            print(
                f"  {phase:7s} time {inside.mean():.2f}, heading changes "
                f"{np.abs(dy_all[inside]).sum() / total:.2f}, net {net:.1f} deg "
                "an episode"
            )
    for i, seed in enumerate(seeds):
        dy = np.degrees(np.diff(y[:, i], axis=0))
        load = f[1:, i] > LOADED
        single = load[:, 0] ^ load[:, 1]
        both = load[:, 0] & load[:, 1]
        feet = [dy[load[:, j], 1 + j].sum() for j in range(2)]
        print(
            f"  seed {seed}: torso {dy[:, 0].sum():+.1f} deg, of it "
            f"{dy[single, 0].sum():+.1f} in single support, "
            f"{dy[both, 0].sum():+.1f} in double; each foot's turn while loaded "
            f"(left, right) {feet[0]:+.1f}, {feet[1]:+.1f} deg"
        )


if __name__ == "__main__":
    main()
