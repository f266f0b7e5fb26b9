"""Closed-loop episode throughput on smooth and rough ground, measured side
by side in one run.

For each ground (default smooth-hard and non-smooth-hard), nsim episodes with
the episode seeds 0..nsim-1 (on rough ground each its own height field):

- closed loop: khr3hv.episode.run (Batch on threads, plugin sensors, MCU and
  the table2 controller stepping all simulations every 10 ms);
- bare batch: Batch.step(nstep=10) of the same models (terrains.make_batch:
  one model per height field) with fixed controls, the same number of calls;
- Python loop: each simulation on its own MjData and model with mj_step, its
  own MCU and table2 controller (nsim = 1), one after the other;
- one thread of bare mj_step on the same scene, standing: the reference for
  the per-thread efficiency = closed-loop steps/s per thread / that rate.

Throughput is simulated physics steps per second over all simulations.
Targets: closed / bare >= 0.8; rough closed loop >= 0.5 x smooth closed
loop; on rough ground the batch at least as fast as the Python loop.

    python scripts/bench_throughput.py [--nsim 16] [--duration 10] [--threads 0]
        [--terrains smooth-hard non-smooth-hard]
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


def grounds(cfg: episode.EpisodeConfig, seeds) -> list:
    t = terrains.get(cfg.terrain)
    return [terrains.replace(t, seed=s) for s in seeds]


def python_loop(cfg, seeds, nstep: int, nticks: int) -> None:
    for s, t in zip(seeds, grounds(cfg, seeds), strict=True):
        model = scene.build_model(terrain=t)
        adr = [model.sensor(n).adr[0] + _V for n in robot.sensor_names()]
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


def bare(cfg, seeds, threads: int, nstep: int, nticks: int) -> None:
    def build(t):
        return scene.build_model(terrain=t)

    batch = terrains.make_batch(build, grounds(cfg, seeds), nthread=threads)
    key = mujoco.mj_name2id(batch.model, mujoco.mjtObj.mjOBJ_KEY, "stable")
    batch.reset(keyframe=key)
    batch.bind("ctrl")[:] = batch.model.key_ctrl[key]
    for _ in range(nticks):
        batch.step(nstep=nstep)


def one_thread(cfg, nstep: int, nticks: int) -> float:
    model = scene.build_model(terrain=terrains.get(cfg.terrain))
    data = mujoco.MjData(model)
    robot.reset(model, data, "stable")
    n = nstep * nticks
    t0 = time.perf_counter()
    for _ in range(n):
        mujoco.mj_step(model, data)
    return n / (time.perf_counter() - t0)


def run(cfg, seeds, threads: int) -> None:
    episode.run(cfg, seeds, nthread=threads)


def timed(f, *args) -> float:
    t0 = time.perf_counter()
    f(*args)
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--nsim", type=int, default=16)
    ap.add_argument("--duration", type=float, default=10.0, help="simulated s")
    ap.add_argument("--threads", type=int, default=0, help="0: all cores")
    ap.add_argument("--terrains", nargs=2, default=["smooth-hard", "non-smooth-hard"])
    a = ap.parse_args()
    threads = a.threads or os.cpu_count() or 1
    seeds = list(range(a.nsim))
    print(
        f"{a.nsim} sims x {a.duration:g} s, {threads} thread(s), {os.cpu_count()} cores"
    )
    print(
        "| ground | closed loop steps/s | bare batch | closed / bare | Python loop "
        "| closed / loop | 1-thread mj_step | per-thread efficiency |"
    )
    print("|---|---|---|---|---|---|---|---|")
    closed = {}
    for name in a.terrains:
        cfg = episode.EpisodeConfig(
            terrain=name, duration=a.duration, perturb_xy=0, perturb_yaw=0
        )
        nstep = round(cfg.adc.period / 1e-3)
        nticks = round(a.duration / cfg.adc.period)
        total = a.nsim * nticks * nstep
        rate = {
            "closed": total / timed(run, cfg, seeds, threads),
            "bare": total / timed(bare, cfg, seeds, threads, nstep, nticks),
            "loop": total / timed(python_loop, cfg, seeds, nstep, nticks),
            "one": one_thread(cfg, nstep, nticks),
        }
        closed[name] = rate["closed"]
        print(
            f"| {name} | {rate['closed']:.0f} | {rate['bare']:.0f} "
            f"| {rate['closed'] / rate['bare']:.2f} "
            f"| {rate['loop']:.0f} | {rate['closed'] / rate['loop']:.2f} "
            f"| {rate['one']:.0f} | {rate['closed'] / threads / rate['one']:.2f} |",
            flush=True,
        )
    smooth, rough = a.terrains
    print(
        f"{rough} / {smooth} closed loop: {closed[rough] / closed[smooth]:.2f} "
        "(target >= 0.5)"
    )


if __name__ == "__main__":
    main()
