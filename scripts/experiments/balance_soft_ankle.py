"""Ankle compliance at touchdown (not adopted): with the IMU balance layer,
the landed foot's ankle servos (pitch and roll) run at a fraction of their
gain for a while after each touchdown, so that the sole could conform to a
bump; the KRS servos' "stretch" setting does this on the real robot.

    .venv/bin/python scripts/experiments/balance_soft_ankle.py PRESET SEEDS \\
        GAIN_FRACTION SECONDS

e.g. `non-smooth-hard 20 0.2 0.2` (results in docs/experiments/balance.md).
The servo gains are changed in each simulation's own model between control
ticks (mujoco.batch caller models, set again after each edit).
"""

import sys
import time

import numpy as np
from khr3hv.controllers import PHASES

from khr3hv import episode, robot
from khr3hv.mcu import ADCConfig

SHIFT, DOWN, PROBE, SWING = (
    PHASES.index(p) for p in ("shift", "down", "probe", "swing")
)
JOINTS = ("ankle_pitch", "ankle_roll")
ACT = {n: i for i, n in enumerate(robot.ACTUATOR_NAMES)}


def main() -> None:
    preset, n, frac, hold = sys.argv[1], int(sys.argv[2]), *map(float, sys.argv[3:5])
    st: dict = {}

    def soften(tick) -> None:
        b = tick.batch
        if not st:
            ms = b.models
            st["models"] = (
                list(ms)
                if isinstance(ms, tuple)
                else [b.get_model(i) for i in range(b.nsim)]
            )
            st["kp"] = st["models"][0].actuator_gainprm[:, 0].copy()
            st["soft"] = np.zeros((b.nsim, 2), bool)
            st["until"] = np.full((b.nsim, 2), -1.0)
            st["prev"] = tick.controller["phase"].copy()
        phase, stance = tick.controller["phase"], tick.controller["stance"]
        # a touchdown ends the swing: the landed foot is the new stance foot
        land = (phase == SHIFT) & np.isin(st["prev"], (DOWN, PROBE, SWING))
        st["until"][land, stance[land]] = tick.t + hold
        st["prev"] = phase.copy()
        soft = st["until"] > tick.t
        changed = np.flatnonzero((soft != st["soft"]).any(1))
        for i in changed:
            m = st["models"][i]
            for j, side in enumerate(robot.SIDES):
                for q in JOINTS:
                    a = ACT[f"{side}_{q}"]
                    k = (frac if soft[i, j] else 1.0) * st["kp"][a]
                    m.actuator_gainprm[a, 0], m.actuator_biasprm[a, 1] = k, -k
        if len(changed):
            b.set_models(st["models"])
        st["soft"] = soft

    t0 = time.time()
    cfg = episode.EpisodeConfig(
        terrain=preset,
        adc=ADCConfig(noise=0.005),
        duration=20.0,
        controller_config={"balance": "imu"},
    )
    m = episode.run(cfg, range(n), nthread=2, on_tick=soften).metrics
    v = m["distance_m"] / 20.0
    print(
        f"{preset}: falls {int(m['fell'].sum())}/{n}, speed min {v.min():.3f} "
        f"mean {v.mean():.3f} m/s, below 0.02 m/s {int((v < 0.02).sum())}, "
        f"fell {np.flatnonzero(m['fell']).tolist()}, {time.time() - t0:.0f} s"
    )


if __name__ == "__main__":
    main()
