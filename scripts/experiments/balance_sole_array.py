"""What a pressure array under each sole would have seen at the lifts
before the balance layer's falls: a MuJoCo touch sensor at each of the
sole's 4 x 3 height-field contact points (ground truth, read by no
controller; the sensors change no dynamics), and per lift of a swing foot
which rows of the stance sole carry load (> 0.3 N), in mm outboard of
the ankle roll axis (-8 inner, +26 middle, +60 outer), tallied for the
last lift before each fall and for every other lift.

    .venv/bin/python scripts/experiments/balance_sole_array.py RMS_MM FIRST:STOP \\
        [K_ROLL K_PITCH]

e.g. `4 0:20` (results in docs/experiments/balance.md): the
non-smooth-hard ground with its RMS height set, `table2` + imu, 20 s,
5 mV ADC noise. With K_ROLL [rad/m] and K_PITCH [rad/m] the layer also
uses that array in single support (an upper bound: a perfect array, read
one tick late): the stance sole's centre of pressure, outboard of the
planned centre of mass (com_target) and ahead of the ankle, is added to
the roll and pitch errors as a tilt of K x its offset.
"""

import collections
import sys

import mujoco
import numpy as np

from khr3hv import controllers, episode, paper, robot, scene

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
    and x [m] ahead of it (the sole frame's origin is on it; y is to the
    left)."""
    adr, out, ahead = [], [], []
    for side, sign in zip(robot.SIDES, (1.0, -1.0), strict=True):
        body = model.body(robot.SOLE_BODIES[side]).id
        names = [
            model.geom(g).name
            for g in range(model.ngeom)
            if model.geom_bodyid[g] == body and "_point_" in model.geom(g).name
        ]
        adr.append([model.sensor(f"{n}_touch").adr[0] for n in names])
        out.append([sign * model.geom(n).pos[1] for n in names])
        ahead.append([model.geom(n).pos[0] for n in names])
    return np.array(adr), np.array(out[0]), np.array(ahead[0])


SINGLE = [controllers.PHASES.index(p) for p in ("lift", "swing", "down", "probe")]


class CopTable2(controllers.Table2):
    """table2 + imu whose tilt errors also take the stance sole's centre of
    pressure in single support (sole: (nsim, 2, n) point forces [N] set
    before each step; y, x: the points' [m] outboard of and ahead of the
    ankle axes)."""

    k_roll = k_pitch = 0.0
    y = x = None
    instances: list = []

    def __init__(self, **kw):
        super().__init__(**kw)
        self.sole = None
        CopTable2.instances.append(self)
        update = self.balance.filter.update

        def with_cop(imu, t):
            tilt, rate = update(imu, t)
            return tilt + self.extra(), rate

        self.balance.filter.update = with_cop

    def extra(self) -> np.ndarray:
        out = np.zeros((self.nsim, 2))
        if self.sole is None:
            return out
        f = self.sole[np.arange(self.nsim), self.stance]  # (nsim, n)
        load = f.sum(1)
        single = np.isin(self.phase, SINGLE) & (load > 5.0)
        safe = np.where(load > 0, load, 1.0)
        cop_y, cop_x = (f @ self.y) / safe, (f @ self.x) / safe
        side = np.where(self.stance == 0, 1.0, -1.0)
        e = cop_y - self.config.com_target
        out[:, 0] = np.where(single, -side * self.k_roll * e, 0.0)
        out[:, 1] = np.where(single, self.k_pitch * cop_x, 0.0)
        return out


def main() -> None:
    seeds = range(*map(int, sys.argv[2].split(":")))
    cop = len(sys.argv) > 4
    if cop:
        CopTable2.k_roll, CopTable2.k_pitch = map(float, sys.argv[3:5])
        controllers.register("table2-cop", controllers.Table2Config)(CopTable2)
    scene.build_model = build_model  # episode.run builds through it
    ground = paper.rough_ground(float(sys.argv[1]))
    cfg = paper.gait_config(ground, "table2-cop" if cop else "table2", "imu", DURATION)
    ticks = []  # (phase, stance, point forces (nsim, 2, n))
    where = {}

    def on_tick(tick):
        if not where:
            where["adr"], where["y"], where["x"] = point_rows(tick.batch.model)
            CopTable2.y, CopTable2.x = where["y"], where["x"]
        sd = tick.batch.bind("sensordata")
        if cop:
            CopTable2.instances[-1].sole = sd[:, where["adr"]]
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
    v = m["distance_m"] / DURATION
    slow = int(((v < 0.02) & ~m["fell"]).sum())
    print(
        f"falls {int(m['fell'].sum())}/{len(r.seeds)}, slow {slow}, speed "
        f"{v.min():.3f} / {v.mean():.3f} m/s"
    )
    print("loaded rows [mm outboard] | last lift before a fall | other lifts")
    for p in sorted(set(last) | set(other)):
        print(f"{p:>12s} | {last[p]} | {other[p]}")


if __name__ == "__main__":
    main()
