"""Episodes: nsim runs of one controller in one mujoco.batch.Batch, and their
metrics from simulator ground truth.

The controller sees only the MCU's ADC samples of each foot's V_out, its
samples of the torso IMU and the time; the metrics below use the
simulator's state (docs/gait.md):

- fall: torso height below FALL_HEIGHT_FRACTION of the standing height, or
  torso tilt (angle of its z axis from vertical) above FALL_TILT.
- completed step: a foot leaves the ground (pad force f_press <= CONTACT_FORCE
  for at least MIN_AIR_TIME), rises at least MIN_LIFT above its lift-off
  height, and touches down again.
- step duration: time between successive completed-step touchdowns.
- transit delay: from a completed step's touchdown (the swing foot's first
  ground contact) to the first control tick at which that foot's V_out
  exceeds V_REF; bounces and short rocks off the ground in between do not
  end it, a real lift-off of that foot (MIN_AIR_TIME and MIN_LIFT) before
  the crossing does (no delay for that step).
- landing speed: the swing foot's downward speed over the control tick in
  which a completed step touches down (the v of the paper's tau_n = W / v).
- forward progress: torso x travelled (at the fall, for a fallen robot).

Physics runs at the model's 1 ms; the controller every ADC period (10 ms):
the batch steps nstep = period / timestep between controller calls, so
metrics have the control period's resolution.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import mujoco
import mujoco.batch
import numpy as np

from khr3hv import controllers, robot, scene, terrains
from khr3hv.config import EpisodeConfig, RunConfig, check_ticks, limit
from khr3hv.events import (
    CONTACT_FORCE,
    FALL_HEIGHT_FRACTION,
    FALL_TILT,
    MIN_AIR_TIME,
    MIN_LIFT,
    Detector,
    in_contact,
    is_fall,
)
from khr3hv.imu import IMU, period_means
from khr3hv.mcu import MCU
from khr3hv.sensor import NOUT, OUTPUTS

_F, _V = OUTPUTS.index("f_press"), OUTPUTS.index("V_out")


@dataclass
class Tick:
    """What on_tick sees at control tick k (time t [s]): the batch (bind() its
    fields for poses), per-foot f_press [N] and V_out [V] (nsim, 2), the ADC
    counts (nsim, 2), the IMU's sampled values (nsim, 6: gyro [rad/s],
    accelerometer [m/s^2]), the controller's state() and which sims still
    step."""

    k: int
    t: float
    batch: Any
    f_press: np.ndarray
    v_out: np.ndarray
    adc_counts: np.ndarray
    controller: dict
    alive: np.ndarray
    imu: np.ndarray | None = None


@dataclass
class EpisodeResult:
    """metrics: name -> (nsim,) array; trace: name -> (nticks, ...) arrays or
    None; seeds and terrain metadata per episode."""

    seeds: list[int]
    terrains: list[dict]
    metrics: dict[str, np.ndarray]
    trace: dict[str, np.ndarray] | None = None
    config: EpisodeConfig | None = None
    # per episode, its completed steps: [foot (0 left), touchdown [s],
    # transit delay [s] (nan: none measured)]
    steps: list[list[list[float]]] | None = None

    def per_episode(self) -> list[dict]:
        return [
            {"seed": s, **{k: _plain(v[i]) for k, v in self.metrics.items()}}
            for i, s in enumerate(self.seeds)
        ]

    def summary(self) -> dict[str, float]:
        m = self.metrics
        return {
            "episodes": len(self.seeds),
            "falls": int(m["fell"].sum()),
            "steps_min": int(m["steps"].min()),
            "steps_mean": float(m["steps"].mean()),
            "distance_min_m": float(m["distance_m"].min()),
            "distance_mean_m": float(m["distance_m"].mean()),
            "mean_step_s": float(np.nanmean(m["mean_step_s"])),
            "mean_transit_delay_s": float(np.nanmean(m["mean_transit_delay_s"])),
        }


# [m] an episode whose torso came this close to its ground's edge while
# still up is warned of: a foot reaches past the edge from there (the sole's
# outer edge is 0.09 m from the torso's mid-plane), a walk drifts sideways
# on bumps, and on grounds too narrow for it most "falls" were walks off the
# edge (docs/terrains.md). Checked every EDGE_EVERY ticks, while the torso
# is within EDGE_TILT of upright: the walks stay within 11 deg with the
# balance layer and 24 deg without it (non-smooth-hard, seeds 0..7, to 1 s
# before a fall), while a robot tipping backwards over its heels reaches the
# ground's back edge, 0.2 m behind the start, before it counts as fallen
EDGE_REACH = 0.1
EDGE_EVERY = 10
EDGE_TILT = math.radians(25)
_EDGE_ZZ = math.cos(EDGE_TILT)


class GroundEdgeWarning(UserWarning):
    """An episode's torso came within EDGE_REACH of its ground's edge while
    the robot was up: a fall after it may be a walk off the ground."""


class _EdgeWatch:
    """The torso's least distance [m] to each episode's ground edge while
    the robot is up and its torso within EDGE_TILT of upright, sampled every
    EDGE_EVERY ticks; warn() names the seeds that came within EDGE_REACH."""

    def __init__(self, ts):
        c = np.array([t.center for t in ts], float)
        h = np.array([t.extent for t in ts], float) / 2
        self.lo, self.hi = c - h, c + h
        self.least = np.full(len(ts), np.inf)

    def update(self, k: int, xy: np.ndarray, zz: np.ndarray, up: np.ndarray) -> None:
        """xy (nsim, 2) the torso's position [m], zz (nsim,) the z
        component of its z axis, up (nsim,) bool."""
        if k % EDGE_EVERY == 0:
            d = np.minimum(xy - self.lo, self.hi - xy).min(1)
            up = up & (zz > _EDGE_ZZ)
            self.least = np.where(up, np.minimum(self.least, d), self.least)

    def warn(self, seeds) -> None:
        near = [s for s, d in zip(seeds, self.least, strict=True) if d < EDGE_REACH]
        if near:
            warnings.warn(
                GroundEdgeWarning(
                    f"seeds {near}: the torso came within {EDGE_REACH} m of the "
                    "ground's edge while up, so a fall may be a walk off the "
                    "ground; widen terrain.extent"
                ),
                stacklevel=3,
            )


def _plain(x):
    """A metric value as a Python scalar (the error is a str already)."""
    return x.item() if hasattr(x, "item") else x


def _terrain_list(config: EpisodeConfig, seeds: Sequence[int]) -> list:
    t = config.terrain
    if isinstance(t, list | tuple):
        if len(t) != len(seeds):
            raise ValueError(f"{len(t)} terrains for {len(seeds)} seeds")
        ts = [terrains.get(x) for x in t]
    else:
        ts = [terrains.get(t)] * len(seeds)
    if config.vary_terrain_seed:
        ts = [terrains.replace(x, seed=int(s)) for x, s in zip(ts, seeds, strict=True)]
    return ts


def perturb_root(qpos: np.ndarray, root: int, seed: int, config: EpisodeConfig):
    """The episode seed's initial torso offset and heading, applied in place
    to one simulation's qpos (root: the free joint's qpos address). The yaw
    turns the keyframe's orientation about world z; it keeps the keyframe's
    small settled pitch, so the soles stay flat on the ground."""
    rng = np.random.default_rng([int(seed), 7])
    dx, dy = rng.uniform(-1, 1, 2) * config.perturb_xy
    yaw = rng.uniform(-1, 1) * config.perturb_yaw
    qpos[root : root + 2] += (dx, dy)
    turn = np.array([math.cos(yaw / 2), 0, 0, math.sin(yaw / 2)])
    quat = np.zeros(4)
    mujoco.mju_mulQuat(quat, turn, np.array(qpos[root + 3 : root + 7], float))
    qpos[root + 3 : root + 7] = quat


def metric_v_ref(controller_config) -> float:
    """V_REF [V] of the transit-delay metric: the controller's threshold, or
    for a controller without one (open-loop) table2's default, so that the
    two are measured alike. controller_config: a config, or its fields as a
    mapping (a recording's resolved scenario)."""
    default = controllers.Table2Config.v_ref
    if isinstance(controller_config, dict):
        return float(controller_config.get("v_ref", default))
    return float(getattr(controller_config, "v_ref", default))


def foot_readings(sensordata: np.ndarray, slices) -> tuple[np.ndarray, np.ndarray]:
    """Per-foot f_press [N] (summed over its pads) and V_out [V] (their mean)
    from sensordata (..., nsensordata); slices from sensor_slices()."""
    sd, adr = np.asarray(sensordata), np.asarray(slices)  # adr: (2, pads per foot)
    # the mean as np.mean takes it (sum, then divide), without its overhead
    return sd[..., adr + _F].sum(-1), sd[..., adr + _V].sum(-1) / adr.shape[1]


def sensor_slices(model: mujoco.MjModel, pads: str) -> list[list[int]]:
    """sensordata start address of each pad sensor, grouped left, right."""
    names = robot.sensor_names(pads)
    per = len(names) // 2
    adr = [int(model.sensor(n).adr[0]) for n in names]
    return [adr[:per], adr[per:]]


# a simulation that raises one of these has diverged: it is stepped no more
UNSTABLE_WARNINGS = tuple(
    int(w)
    for w in (
        mujoco.mjtWarning.mjWARN_BADQPOS,
        mujoco.mjtWarning.mjWARN_BADQVEL,
        mujoco.mjtWarning.mjWARN_BADQACC,
    )
)
_UNSTABLE = np.array(UNSTABLE_WARNINGS)


class _ControllerGuard:
    """Calls into a controller. One from another package that raises (made,
    reset or stepped), and any that returns targets of the wrong shape or
    not finite, fails its simulations with the error (`error`, and
    `diverged` as a diverged one is) instead of stopping the batch with a
    traceback; the built-ins' exceptions propagate (this package's bugs)."""

    def __init__(self, name: str, nsim: int, nu: int):
        self.name, self.shape = name, (nsim, nu)
        cls = controllers.controller_class(name)
        self.foreign = cls.__module__.split(".")[0] != "khr3hv"
        self.error: str | None = None

    def call(self, fn, *args):
        try:
            return fn(*args)
        except Exception as e:
            if not self.foreign:
                raise
            self.error = f"controller {self.name!r} raised {type(e).__name__}: {e}"
            return None

    def targets(self, fn, *args):
        u = self.call(fn, *args)
        if self.error is not None:
            return None
        u = np.asarray(u, dtype=float)
        if u.shape != self.shape:
            self.error = (
                f"controller {self.name!r} returned targets of shape {u.shape}; "
                f"expected (nsim, nu) = {self.shape}"
            )
            return None
        if not np.isfinite(u).all():
            self.error = (
                f"controller {self.name!r} returned targets that are not finite"
            )
            return None
        return u


def _check(seeds: Sequence[int]) -> list[int]:
    """The seeds as ints, checked as the run field `seed` is."""
    seed = limit(RunConfig, "seed")
    return [seed.convert(s, f"seeds[{i}]") for i, s in enumerate(seeds)]


def run(
    config: EpisodeConfig | None = None,
    seeds: Sequence[int] = (0,),
    *,
    trace: bool = False,
    nthread: int = 0,
    on_tick: Callable[[Tick], None] | None = None,
) -> EpisodeResult:
    """Run len(seeds) episodes in one Batch; deterministic for given seeds.

    on_tick, if given, is called at every control tick, before the physics
    steps, with a Tick (live views: copy what you keep). A simulation that
    raises or warns of an unstable state (NaN/huge qpos, qvel, qacc) is marked
    `diverged`, is no longer stepped, and keeps its metrics up to then; one that
    warns otherwise (e.g. contact buffer full) is marked `warned`.

    Each seed must be an integer in [0, 2**31 - 1] and duration a whole
    number of control periods (adc.period): else ValueError naming the field.
    """
    config = config or EpisodeConfig()
    seeds = _check(seeds)
    nsim = len(seeds)
    if nsim < 1:
        raise ValueError("seeds must hold at least one seed")
    ts = _terrain_list(config, seeds)

    def build(t):
        return scene.build_model(terrain=t, sensor=config.sensor, pads=config.pads)

    batch = terrains.make_batch(build, ts, nthread=nthread)
    model = batch.model
    dt = model.opt.timestep
    nstep = round(config.adc.period / dt)
    if nstep < 1 or abs(nstep * dt - config.adc.period) > 1e-9:
        raise ValueError(
            f"adc.period = {config.adc.period!r} s must be a multiple of the "
            f"timestep {dt!r} s"
        )
    period = nstep * dt
    check_ticks(config.duration, period, "EpisodeConfig.duration")
    nticks = round(config.duration / period)

    qpos, ctrl = batch.bind("qpos"), batch.bind("ctrl")
    sdata = batch.bind("sensordata")
    xpos, xmat = batch.bind("xpos"), batch.bind("xmat")
    torso = model.body(robot.TORSO_BODY).id
    feet = [model.body(robot.FOOT_BODIES[s]).id for s in robot.SIDES]
    sadr = np.array(sensor_slices(model, config.pads))
    gyro, acc = (model.sensor(n).adr[0] for n in robot.IMU_SENSORS)
    xquat, qvel = batch.bind("xquat"), batch.bind("qvel")
    vadr = model.joint(robot.ROOT_JOINT).dofadr[0]  # world linear velocity
    q0 = v0 = None  # the torso's attitude and velocity at the last tick

    key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "stable")
    batch.reset(keyframe=key, stage=mujoco.mjtStage.mjSTAGE_NONE)
    root = model.joint(robot.ROOT_JOINT).qposadr[0]
    for i, s in enumerate(seeds):
        perturb_root(qpos[i], root, s, config)
    batch.forward()

    mcu = MCU(config.adc, nsim=nsim, nchannel=2, seed=seeds)
    imu = IMU(config.imu, nsim=nsim, seed=seeds)
    errors = np.full(nsim, "", dtype=object)  # a controller's fault, per sim
    guard = _ControllerGuard(config.controller, nsim, model.nu)
    ctl_config = controllers.make_config(config.controller, config.controller_config)
    cls = controllers.controller_class(config.controller)
    ctl = guard.call(lambda: cls(nsim=nsim, config=ctl_config))
    v_ref = metric_v_ref(ctl_config)
    first = guard.targets(ctl.reset) if ctl is not None else None
    if first is not None:
        ctrl[:] = first

    def read():
        return foot_readings(sdata, sadr)

    m = Metrics(nsim, v_ref, period)
    x_start = xpos[:, torso, 0].copy()
    edge = _EdgeWatch(ts)
    tr = {} if trace else None
    alive = np.ones(nsim, bool)
    diverged = np.zeros(nsim, bool)
    if guard.error is not None:  # the controller failed before the first tick
        errors[:], diverged[:], alive[:] = guard.error, True, False
        m.freeze(diverged)
    for k in range(nticks if alive.any() else 0):
        t = k * period
        f, v = read()
        counts, volts = mcu.read(v)
        q1, v1 = xquat[:, torso].copy(), qvel[:, vadr : vadr + 3].copy()
        if k == 0:  # nothing to average yet: the sensors' own values
            true = sdata[:, gyro : gyro + 3], sdata[:, acc : acc + 3]
        else:
            true = period_means(q0, q1, v0, v1, period)
        q0, v0 = q1, v1
        _, imu_si = imu.read(*true)
        u = guard.targets(ctl.step, volts, t, imu_si)
        if u is None:
            # every simulation this controller steps has failed with it
            errors[alive] = guard.error
            diverged |= alive
            m.freeze(alive)
            alive[:] = False
            break
        ctrl[:] = u
        m.update(k, t, f, v, xpos[:, feet, 2], xpos[:, torso], xmat[:, torso, 8], alive)
        edge.update(k, xpos[:, torso, :2], xmat[:, torso, 8], ~m.fell & alive)
        if on_tick is not None:
            on_tick(Tick(k, t, batch, f, v, counts, ctl.state(), alive, imu_si))
        if tr is not None:
            st = ctl.state()
            row = {
                "time": np.float64(t),
                "v_out": v,
                "adc_counts": counts,
                "f_press": f,
                "contact": f > CONTACT_FORCE,
                "foot_x": xpos[:, feet, 0].copy(),
                "foot_z": xpos[:, feet, 2].copy(),
                "torso_pos": xpos[:, torso].copy(),
                "torso_zaxis": xmat[:, torso, 2::3].copy(),
                "imu": imu_si,
                **{f"ctl_{n}": a for n, a in st.items()},
            }
            for n, a in row.items():
                tr.setdefault(n, []).append(a)
        if not alive.any():
            break
        ids = None if alive.all() else np.flatnonzero(alive)
        try:
            batch.step(ids=ids, nstep=nstep)
        except mujoco.batch.SimulationError as e:
            diverged[e.ids] = True
        diverged |= (batch.warning[:, _UNSTABLE, 1] > 0).any(1)
        if diverged.any():
            m.freeze(diverged & alive)
        alive &= ~diverged
    edge.warn(seeds)
    metrics = m.finish(x_start, xpos[:, torso, 0])
    metrics["diverged"] = diverged
    metrics["error"] = errors
    metrics["warned"] = (batch.warning[:, :, 1] > 0).any(1) & ~diverged
    if tr is not None:
        tr = {n: np.stack(a) for n, a in tr.items()}
    return EpisodeResult(
        seeds=seeds,
        terrains=[t.metadata() for t in ts],
        metrics=metrics,
        trace=tr,
        config=config,
        steps=m.steps,
    )


class Metrics:
    """Ground-truth bookkeeping per control tick, vectorised over sims (also
    what khr3hv.recording.read rebuilds a recording's metrics with); the gait
    events are khr3hv.events.Detector's, fed one tick at a time."""

    def __init__(self, nsim: int, v_ref: float, period: float):
        self.nsim, self.v_ref, self.period = nsim, v_ref, period
        self.events = Detector(nsim, min_air=MIN_AIR_TIME)
        self.fell = np.zeros(nsim, bool)
        self.fall_time = np.full(nsim, np.nan)
        self.x_fall = np.full(nsim, np.nan)
        self.touchdowns = self.events.touchdowns
        self.steps = self.events.steps
        self.delays = self.events.delays
        self.land_speed: list[list[float]] = [[] for _ in range(nsim)]
        self.z_prev = np.full((nsim, 2), np.nan)
        self.peak = np.zeros((nsim, 2))
        self.x_last = np.zeros(nsim)
        self.x_frozen = np.full(nsim, np.nan)

    def freeze(self, ids):
        """Keep these simulations' progress as of the last good tick (a
        diverged simulation may have been reset by MuJoCo)."""
        self.x_frozen = np.where(ids, self.x_last, self.x_frozen)

    def update(self, k, t, f, v, foot_z, torso_pos, torso_zz, alive):
        live = ~self.fell & alive
        self.x_last = np.where(alive, torso_pos[:, 0], self.x_last)
        # the masked updates below are skipped where their mask is empty (most
        # ticks): the same result with fewer numpy calls per tick
        fall = live & is_fall(torso_pos[:, 2], torso_zz)
        if fall.any():
            self.fell |= fall
            self.fall_time[fall] = t
            self.x_fall[fall] = torso_pos[fall, 0]
        live = ~self.fell
        # tick 0 is the reset's forward pass (no warm start): a force spike
        if k > 0:
            self.peak = np.where(live[:, None], np.maximum(self.peak, f), self.peak)
        step = self.events.sample(float(t), in_contact(f), v > self.v_ref, foot_z, live)
        if step.any():
            for i, j in zip(*np.nonzero(step), strict=True):
                # downward foot speed over the tick that ended in contact
                speed = (self.z_prev[i, j] - foot_z[i, j]) / self.period
                self.land_speed[i].append(speed)
        self.z_prev = foot_z.copy()

    def finish(self, x_start, x_end) -> dict[str, np.ndarray]:
        x_end = np.where(np.isnan(self.x_frozen), x_end, self.x_frozen)
        x = np.where(self.fell, self.x_fall, x_end)

        def mean(a):
            return float(np.mean(a)) if len(a) else np.nan

        return {
            "fell": self.fell.copy(),
            "fall_time_s": self.fall_time.copy(),
            "steps": np.array([len(td) for td in self.touchdowns]),
            "distance_m": x - x_start,
            "mean_step_s": np.array([mean(np.diff(td)) for td in self.touchdowns]),
            "mean_transit_delay_s": np.array([mean(d) for d in self.delays]),
            "mean_land_speed_m_s": np.array([mean(v) for v in self.land_speed]),
            "peak_force_l_n": self.peak[:, 0].copy(),
            "peak_force_r_n": self.peak[:, 1].copy(),
        }


def replace(config: EpisodeConfig, **changes) -> EpisodeConfig:
    return dataclasses.replace(config, **changes)


__all__ = [
    "CONTACT_FORCE",
    "FALL_HEIGHT_FRACTION",
    "FALL_TILT",
    "MIN_AIR_TIME",
    "MIN_LIFT",
    "NOUT",
    "UNSTABLE_WARNINGS",
    "EpisodeConfig",
    "EpisodeResult",
    "Metrics",
    "metric_v_ref",
    "replace",
    "run",
]
