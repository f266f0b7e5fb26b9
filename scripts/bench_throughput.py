"""Closed-loop episode throughput on smooth and rough ground, and how much
of it is physics, measured side by side in one run.

For each ground (default smooth-hard and non-smooth-hard) and batch size
(default 16 and 1 episodes), episodes with the seeds 0..nsim-1 (on rough
ground each its own height field), table2 with the balance layer (or
`--balance none`):

- closed loop: khr3hv.episode.run (Batch on threads, plugin sensors, MCU,
  IMU and the controller stepping all simulations every 10 ms), building
  included; its physics share is the time spent inside Batch.step over the
  whole call;
- replay: the same models and the controls the closed loop sent, replayed
  tick by tick into Batch.step: the same physics with no Python around it
  (the fair reference; a standing robot's physics is cheaper than a
  walking one's);
- Python loop (16-episode rows only): each simulation on its own MjData with
  mj_step, its own MCU, IMU and controller (nsim = 1), one after another;
- one thread of bare mj_step on the same scene, standing: the reference for
  the per-thread efficiency = closed-loop steps/s per thread / that rate.

Throughput is simulated physics steps per second over all simulations.
Targets: physics share >= 0.93 for 16 episodes and >= 0.75 for one; rough
closed loop >= 0.5 x smooth closed loop; on rough ground the batch at least
as fast as the Python loop.

    python scripts/bench_throughput.py [--nsims 16 1] [--duration 5] [--threads 0]
        [--terrains smooth-hard non-smooth-hard] [--balance imu] [--repeats 1]
"""

from __future__ import annotations

import argparse
import os
import time

import mujoco
import mujoco.batch
import numpy as np

from khr3hv import controllers, episode, robot, scene, terrains
from khr3hv.imu import IMU, period_means
from khr3hv.mcu import MCU


class StepTimer:
    """Time spent inside mujoco.batch.Batch.step while active."""

    def __init__(self):
        self.spent = 0.0
        self._step = mujoco.batch.Batch.step

    def __enter__(self):
        timer, step = self, self._step

        def timed(batch, *a, **k):
            t0 = time.perf_counter()
            try:
                return step(batch, *a, **k)
            finally:
                timer.spent += time.perf_counter() - t0

        mujoco.batch.Batch.step = timed
        return self

    def __exit__(self, *exc):
        mujoco.batch.Batch.step = self._step


def grounds(cfg: episode.EpisodeConfig, seeds) -> list:
    t = terrains.get(cfg.terrain)
    return [terrains.replace(t, seed=s) for s in seeds]


def closed_loop(cfg, seeds, threads, repeats=1):
    """(wall s, s inside Batch.step, the controls of every tick): timed as
    a user runs it (repeats times: the run with the median physics share),
    then run again (deterministic) to keep the controls."""
    runs = []
    for _ in range(repeats):
        with StepTimer() as timer:
            t0 = time.perf_counter()
            episode.run(cfg, seeds, nthread=threads)
            runs.append((time.perf_counter() - t0, timer.spent))
    wall, spent = sorted(runs, key=lambda r: r[1] / r[0])[len(runs) // 2]
    ctrls = []

    def keep(tick):
        ctrls.append(np.array(tick.batch.bind("ctrl")))

    episode.run(cfg, seeds, nthread=threads, on_tick=keep)
    return wall, spent, ctrls


def replay(cfg, seeds, threads, nstep, ctrls) -> float:
    """Seconds to step the closed loop's models with its recorded controls."""

    def build(t):
        return scene.build_model(terrain=t, sensor=cfg.sensor, pads=cfg.pads)

    batch = terrains.make_batch(build, grounds(cfg, seeds), nthread=threads)
    key = mujoco.mj_name2id(batch.model, mujoco.mjtObj.mjOBJ_KEY, "stable")
    batch.reset(keyframe=key, stage=mujoco.mjtStage.mjSTAGE_NONE)
    qpos = batch.bind("qpos")
    root = batch.model.joint(robot.ROOT_JOINT).qposadr[0]
    for i, s in enumerate(seeds):
        episode.perturb_root(qpos[i], root, s, cfg)
    batch.forward()
    ctrl = batch.bind("ctrl")
    t0 = time.perf_counter()
    for u in ctrls:
        ctrl[:] = u
        batch.step(nstep=nstep)
    return time.perf_counter() - t0


def python_loop(cfg, seeds, nstep: int, nticks: int) -> None:
    for s, t in zip(seeds, grounds(cfg, seeds), strict=True):
        model = scene.build_model(terrain=t)
        sadr = np.array(episode.sensor_slices(model, cfg.pads))
        torso = model.body(robot.TORSO_BODY).id
        vadr = model.joint(robot.ROOT_JOINT).dofadr[0]
        data = mujoco.MjData(model)
        robot.reset(model, data, "stable")
        ctl = controllers.make(cfg.controller, 1, cfg.controller_config)
        mcu = MCU(cfg.adc, nsim=1, nchannel=2, seed=[s])
        imu = IMU(cfg.imu, nsim=1, seed=[s])
        data.ctrl[:] = ctl.reset()[0]
        q0 = v0 = None
        for k in range(nticks):
            _, v = episode.foot_readings(data.sensordata[None], sadr)
            _, volts = mcu.read(v)
            q1 = data.xquat[torso][None].copy()
            v1 = data.qvel[vadr : vadr + 3][None].copy()
            if k > 0:
                _, imu_si = imu.read(*period_means(q0, q1, v0, v1, cfg.adc.period))
            else:
                _, imu_si = imu.read(np.zeros((1, 3)), np.zeros((1, 3)))
            q0, v0 = q1, v1
            data.ctrl[:] = ctl.step(volts, k * cfg.adc.period, imu_si)[0]
            for _ in range(nstep):
                mujoco.mj_step(model, data)


def one_thread(cfg, nstep: int, nticks: int) -> float:
    model = scene.build_model(terrain=terrains.get(cfg.terrain))
    data = mujoco.MjData(model)
    robot.reset(model, data, "stable")
    n = nstep * nticks
    t0 = time.perf_counter()
    for _ in range(n):
        mujoco.mj_step(model, data)
    return n / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--nsims", type=int, nargs="+", default=[16, 1])
    ap.add_argument("--duration", type=float, default=5.0, help="simulated s")
    ap.add_argument("--threads", type=int, default=0, help="0: all cores")
    ap.add_argument("--terrains", nargs=2, default=["smooth-hard", "non-smooth-hard"])
    ap.add_argument("--balance", default="imu", choices=["imu", "none"])
    ap.add_argument(
        "--repeats",
        type=int,
        default=1,
        help="closed-loop runs per row; the one with the median physics share "
        "is reported (a shared machine's noise)",
    )
    a = ap.parse_args()
    threads = a.threads or os.cpu_count() or 1
    cc = controllers.make_config("table2", {"balance": a.balance})
    print(
        f"table2, balance {a.balance}, {a.duration:g} s simulated, {threads} "
        f"thread(s), {os.cpu_count()} cores"
    )
    print(
        "| ground | episodes | closed loop steps/s | physics share | replay steps/s "
        "| closed / replay | Python loop | closed / loop | 1-thread mj_step "
        "| per-thread efficiency |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    closed = {}
    # warm: imports, the plugin, the controller's centre-of-mass model
    episode.run(episode.EpisodeConfig(duration=0.1, controller_config=cc))
    for name in a.terrains:
        cfg = episode.EpisodeConfig(
            terrain=name,
            duration=a.duration,
            perturb_xy=0,
            perturb_yaw=0,
            controller_config=cc,
        )
        nstep = round(cfg.adc.period / 1e-3)
        nticks = round(a.duration / cfg.adc.period)
        one = one_thread(cfg, nstep, nticks)
        for nsim in a.nsims:
            seeds = list(range(nsim))
            total = nsim * nticks * nstep
            wall, physics, ctrls = closed_loop(cfg, seeds, threads, a.repeats)
            rate = total / wall
            rep = total / replay(cfg, seeds, threads, nstep, ctrls)
            closed[name, nsim] = rate
            if nsim > 1:
                t0 = time.perf_counter()
                python_loop(cfg, seeds, nstep, nticks)
                loop = total / (time.perf_counter() - t0)
                loop_cols = f"{loop:.0f} | {rate / loop:.2f}"
            else:
                loop_cols = "- | -"
            print(
                f"| {name} | {nsim} | {rate:.0f} | {physics / wall:.2f} | {rep:.0f} "
                f"| {rate / rep:.2f} | {loop_cols} | {one:.0f} "
                f"| {rate / threads / one:.2f} |",
                flush=True,
            )
    smooth, rough = a.terrains
    for nsim in a.nsims:
        print(
            f"{rough} / {smooth} closed loop, {nsim} episodes: "
            f"{closed[rough, nsim] / closed[smooth, nsim]:.2f} (target >= 0.5)"
        )


if __name__ == "__main__":
    main()
