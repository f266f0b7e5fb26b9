"""Gait trials on the paper's presets: falls, steps and speed per preset.

    .venv/bin/python scripts/experiments/gait_trials.py CONTROLLER DURATION \\
        PRESET[,PRESET...] FIRST:STOP ['{"config": "overrides"}'] \\
        ['{"terrain": "overrides"}']

e.g. `table2 20 smooth-hard,non-smooth-hard 0:5 '{"n_steps": 60}'`
(results in docs/experiments/gait_true_foot.md). "slow": episodes under
0.02 m/s that did not fall.
"""

import json
import sys
import time

import numpy as np

from khr3hv import episode, terrains
from khr3hv.mcu import ADCConfig


def trial(terrain, controller: str, duration: float, over=None):
    """The trials' episode: 5 mV ADC noise, the controller's fields `over`."""
    return episode.EpisodeConfig(
        terrain=terrain,
        controller=controller,
        duration=duration,
        adc=ADCConfig(noise=0.005),
        controller_config=over,
    )


def main() -> None:
    ctl, dur, presets, span = sys.argv[1:5]
    dur = float(dur)
    seeds = range(*map(int, span.split(":")))
    over = json.loads(sys.argv[5]) if len(sys.argv) > 5 else None
    ground = json.loads(sys.argv[6]) if len(sys.argv) > 6 else {}
    for name in presets.split(","):
        t0 = time.time()
        t = terrains.replace(terrains.get(name), **ground)
        m = episode.run(trial(t, ctl, dur, over), seeds=seeds, nthread=2).metrics
        v = m["distance_m"] / dur
        print(
            f"{name:16s} {ctl} falls {int(m['fell'].sum())}/{len(seeds)} "
            f"slow {int(((v < 0.02) & ~m['fell']).sum())} "
            f"steps {m['steps'].tolist()} v_min {v.min():.4f} v_mean {v.mean():.4f} "
            f"step_s {np.nanmean(m['mean_step_s']):.3f} "
            f"fall_s {np.round(m['fall_time_s'], 1).tolist()} "
            f"slow seeds {[seeds[i] for i in np.flatnonzero((v < 0.02) & ~m['fell'])]} "
            f"fell seeds {[seeds[i] for i in np.flatnonzero(m['fell'])]} "
            f"{time.time() - t0:.0f}s",
            flush=True,
        )


if __name__ == "__main__":
    main()
