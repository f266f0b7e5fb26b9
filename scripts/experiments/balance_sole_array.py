"""What a pressure array under each sole would have seen at the lifts
before the balance layer's falls: a MuJoCo touch sensor at each of the
sole's 4 x 3 height-field contact points (ground truth, read by no
controller; the sensors change no dynamics), and per lift of a swing foot
which rows of the stance sole carry load (> 0.3 N), in mm outboard of
the ankle roll axis (-8 inner, +26 middle, +60 outer), tallied for the
last lift before each fall and for every other lift.

    .venv/bin/python scripts/experiments/balance_sole_array.py RMS_MM FIRST:STOP

e.g. `4 0:20` (results in docs/experiments/balance.md): the
non-smooth-hard ground with its RMS height set, `table2` + imu, 20 s,
5 mV ADC noise.
"""

import collections
import sys

import mujoco
import numpy as np

from khr3hv import controllers, episode, robot, scene, terrains
from khr3hv.mcu import ADCConfig

DURATION = 20.0
LOADED = 0.3  # [N] on a point: it carries load
_build_spec = scene.build_spec


def build_model(**kw) -> mujoco.MjModel:
    """The scene with a touch sensor on a site around each sole point."""
    spec = _build_spec(**kw)
    for side in robot.SIDES:
        sole = spec.body(robot.SOLE_BODIES[side])
        for g in [g for g in sole.geoms if "_point_" in g.name]:
            site = sole.add_site(name=f"{g.name}_site", pos=list(g.pos))
            site.type, site.size = mujoco.mjtGeom.mjGEOM_SPHERE, [0.004, 0, 0]
            spec.add_sensor(
                name=f"{g.name}_touch",
                type=mujoco.mjtSensor.mjSENS_TOUCH,
                objtype=mujoco.mjtObj.mjOBJ_SITE,
                objname=site.name,
            )
    return spec.compile()


def point_rows(model: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray]:
    """(2, n) sensordata addresses of each foot's point sensors, left then
    right, and (n,) their points' y [m] outboard of the ankle roll axis
    (the sole frame's origin is on it; y is to the left)."""
    adr, out = [], []
    for side, sign in zip(robot.SIDES, (1.0, -1.0), strict=True):
        body = model.body(robot.SOLE_BODIES[side]).id
        names = [
            model.geom(g).name
            for g in range(model.ngeom)
            if model.geom_bodyid[g] == body and "_point_" in model.geom(g).name
        ]
        adr.append([model.sensor(f"{n}_touch").adr[0] for n in names])
        out.append([sign * model.geom(n).pos[1] for n in names])
    return np.array(adr), np.array(out[0])


def main() -> None:
    rms = float(sys.argv[1]) * 1e-3
    seeds = range(*map(int, sys.argv[2].split(":")))
    scene.build_model = build_model  # episode.run builds through it
    ground = terrains.replace(
        terrains.get("non-smooth-hard"), amplitude=rms, height_range=max(0.02, 6 * rms)
    )
    cfg = episode.EpisodeConfig(
        terrain=ground,
        duration=DURATION,
        adc=ADCConfig(noise=0.005),
        controller_config={"balance": "imu"},
    )
    ticks = []  # (phase, stance, point forces (nsim, 2, n))
    where = {}

    def on_tick(tick):
        if not where:
            where["adr"], where["y"] = point_rows(tick.batch.model)
        sd = tick.batch.bind("sensordata")
        c = tick.controller
        ticks.append((c["phase"], c["stance"], sd[:, where["adr"]].copy()))

    r = episode.run(cfg, seeds=seeds, nthread=2, on_tick=on_tick)
    m = r.metrics
    y_mm = np.round(where["y"] * 1e3).astype(int)
    lift = controllers.PHASES.index("lift")
    last, other = collections.Counter(), collections.Counter()
    for i in range(len(r.seeds)):
        end = len(ticks) if not m["fell"][i] else round(m["fall_time_s"][i] / 0.01)
        pats = []
        for k in range(1, min(end, len(ticks))):
            phase, stance, f = ticks[k]
            if phase[i] == lift and ticks[k - 1][0][i] != lift:
                rows = sorted({int(y) for y in y_mm[f[i, stance[i]] > LOADED]})
                pats.append(" ".join(f"{y:+d}" for y in rows) or "none")
        if m["fell"][i] and pats:
            last[pats.pop()] += 1
        other.update(pats)
    print(f"falls {int(m['fell'].sum())}/{len(r.seeds)}")
    print("loaded rows [mm outboard] | last lift before a fall | other lifts")
    for p in sorted(set(last) | set(other)):
        print(f"{p:>12s} | {last[p]} | {other[p]}")


if __name__ == "__main__":
    main()
