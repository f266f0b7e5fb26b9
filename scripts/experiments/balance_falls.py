"""Where and how the balance layer's falls happen on the non-smooth-hard
ground at a given RMS height: per fall, the gait's phases over its last
2 s and the torso's tilt and the layer's corrections before it; then a
tally by the phase at the fall and the direction the torso went.

    .venv/bin/python scripts/experiments/balance_falls.py RMS_MM FIRST:STOP \\
        ['{"controller": "overrides"}']

e.g. `4 0:20` (results in docs/experiments/balance.md). 20 s, 5 mV ADC
noise, `table2` + imu, the overrides on top.
"""

import collections
import json
import math
import sys

import numpy as np

from khr3hv import controllers, episode, paper

DURATION = 20.0
LEFT = 0


def direction(zaxis, stance: int) -> str:
    """Where the torso's z axis (world, (3,)) leans: forward / back, or
    over the stance foot's outer edge (outward) / towards the other foot."""
    zx, zy, zz = zaxis
    pitch, roll = math.atan2(zx, zz), math.atan2(zy, zz)  # roll > 0: to the left
    if abs(pitch) > abs(roll):
        return "forward" if pitch > 0 else "back"
    to_left = roll > 0
    return "outward" if to_left == (stance == LEFT) else "inward"


def main() -> None:
    ground = paper.rough_ground(float(sys.argv[1]))
    seeds = range(*map(int, sys.argv[2].split(":")))
    over = json.loads(sys.argv[3]) if len(sys.argv) > 3 else {}
    cfg = episode.replace(
        paper.gait_config(ground, "table2", "imu", DURATION),
        controller_config={"balance": "imu", **over},
    )
    r = episode.run(cfg, seeds=seeds, nthread=2, trace=True)
    m, tr = r.metrics, r.trace
    v = m["distance_m"] / DURATION
    print(f"falls {int(m['fell'].sum())}/{len(seeds)}, speed {np.round(v, 3).tolist()}")
    tally = collections.Counter()
    for i, s in enumerate(r.seeds):
        if not m["fell"][i]:
            continue
        k = round(m["fall_time_s"][i] / cfg.adc.period)
        phase, stance = tr["ctl_phase"][:, i], tr["ctl_stance"][:, i]
        changes = [j for j in range(max(1, k - 200), k + 1) if phase[j] != phase[j - 1]]
        seq = " ".join(
            f"{controllers.PHASES[phase[j]]}@{tr['time'][j]:.2f}" for j in changes
        )
        where = direction(tr["torso_zaxis"][k, i], stance[k])
        tally[controllers.PHASES[phase[k]], where] += 1
        print(f"seed {s}: fell at {m['fall_time_s'][i]:.2f} s, {where}, {seq}")
        for back in (100, 50, 30, 15, 0):
            j = max(0, k - back)
            zx, zy, zz = tr["torso_zaxis"][j, i]
            print(
                f"    {tr['time'][j]:6.2f} s {controllers.PHASES[phase[j]]:6s} stance "
                f"{'LR'[stance[j]]} pitch {math.degrees(math.atan2(zx, zz)):+4.0f} "
                f"roll {math.degrees(math.atan2(zy, zz)):+4.0f} deg, pads "
                f"{np.round(tr['f_press'][j, i], 1).tolist()} N, ankle correction "
                f"pitch {tr['ctl_balance_ankle_pitch'][j, i]:+.2f} roll "
                f"{tr['ctl_balance_ankle_roll'][j, i]:+.2f} rad"
            )
    print("by phase at the fall and direction:")
    for (ph, where), n in sorted(tally.items(), key=lambda x: -x[1]):
        print(f"  {ph:6s} {where:8s} {n}")


if __name__ == "__main__":
    main()
