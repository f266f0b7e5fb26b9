"""Closed-loop sweep throughput against bare Batch.step and against a plain
per-simulation Python loop, measured side by side in one run on one scene.

- closed loop: khr3hv.episode.run (Batch on threads, plugin sensors, MCU and
  the table2 controller stepping all simulations at once every 10 ms);
- bare: Batch.step(nstep=10) of the same model with fixed controls (the
  stable pose), the same number of calls;
- Python loop: each simulation on its own MjData with mj_step, its own MCU
  and table2 controller (nsim = 1), one after the other.

Throughput is simulated physics steps per second over all simulations.
Targets: closed / bare >= 0.8, closed / Python loop >= 3.

    python scripts/bench_throughput.py [--nsim 16] [--duration 2] [--threads 0]
"""

from __future__ import annotations

import argparse
import os
import time

import mujoco
import mujoco.batch

from khr3hv import controllers, episode, robot, scene, terrains
from khr3hv.mcu import MCU
from khr3hv.sensor import OUTPUTS

_V = OUTPUTS.index("V_out")


def python_loop(cfg: episode.EpisodeConfig, seeds, nstep: int, nticks: int) -> None:
    model = scene.build_model(terrain=terrains.get(cfg.terrain))
    adr = [model.sensor(n).adr[0] + _V for n in robot.sensor_names()]
    for s in seeds:
        data = mujoco.MjData(model)
        robot.reset(model, data, "stable")
        ctl = controllers.make(cfg.controller, 1)
        mcu = MCU(cfg.adc, nsim=1, nchannel=2, seed=[s])
        data.ctrl[:] = ctl.reset()[0]
        for k in range(nticks):
            _, volts = mcu.read(data.sensordata[adr][None])
            data.ctrl[:] = ctl.step(volts, k * cfg.adc.period)[0]
            for _ in range(nstep):
                mujoco.mj_step(model, data)


def bare(model: mujoco.MjModel, nsim: int, threads: int, nstep: int, nticks: int):
    batch = mujoco.batch.Batch(model, nsim, threads)
    key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "stable")
    batch.reset(keyframe=key)
    batch.bind("ctrl")[:] = model.key_ctrl[key]
    for _ in range(nticks):
        batch.step(nstep=nstep)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--nsim", type=int, default=16)
    ap.add_argument("--duration", type=float, default=2.0, help="simulated s")
    ap.add_argument("--threads", type=int, default=0, help="0: all cores")
    ap.add_argument("--terrain", default="smooth-hard")
    a = ap.parse_args()
    threads = a.threads or os.cpu_count() or 1
    cfg = episode.EpisodeConfig(
        terrain=a.terrain, duration=a.duration, perturb_xy=0, perturb_yaw=0
    )
    model = scene.build_model(terrain=terrains.get(a.terrain))
    nstep = round(cfg.adc.period / model.opt.timestep)
    nticks = round(a.duration / cfg.adc.period)
    seeds = list(range(a.nsim))
    total = a.nsim * nticks * nstep

    t0 = time.perf_counter()
    episode.run(cfg, seeds, nthread=threads)
    t_closed = time.perf_counter() - t0
    t0 = time.perf_counter()
    bare(model, a.nsim, threads, nstep, nticks)
    t_bare = time.perf_counter() - t0
    t0 = time.perf_counter()
    python_loop(cfg, seeds, nstep, nticks)
    t_loop = time.perf_counter() - t0

    rate = {
        k: total / t
        for k, t in [("closed", t_closed), ("bare", t_bare), ("loop", t_loop)]
    }
    print(
        f"{a.nsim} sims x {a.duration:g} s on {a.terrain!r}, {threads} thread(s), "
        f"{os.cpu_count()} cores, {total} steps each way"
    )
    print(f"closed loop (episode.run):  {rate['closed']:10.0f} steps/s")
    print(f"bare Batch.step:            {rate['bare']:10.0f} steps/s")
    print(f"Python loop with mj_step:   {rate['loop']:10.0f} steps/s")
    print(f"closed / bare:  {rate['closed'] / rate['bare']:.2f} (target >= 0.8)")
    print(f"closed / loop:  {rate['closed'] / rate['loop']:.2f} (target >= 3)")


if __name__ == "__main__":
    main()
