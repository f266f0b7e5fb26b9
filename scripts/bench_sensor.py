"""Steps per second of the robot scene with its two FlexiForce plugin sensors
against the same scene with two MuJoCo `touch` sensors on the same sites,
measured side by side (interleaved rounds) in one run. Target ratio >= 0.9.

Usage: python scripts/bench_sensor.py [--steps 4000] [--rounds 7]
"""

import argparse
import time

import mujoco
import numpy as np

from khr3hv import robot, scene


def touch_variant() -> mujoco.MjModel:
    spec = scene.build_spec()
    for side in robot.SIDES:
        name = f"{side}_foot_pressure"
        site = robot.pad_site(name)
        spec.delete(spec.sensor(name))  # also deletes its plugin instance
        spec.add_sensor(
            name=name,
            type=mujoco.mjtSensor.mjSENS_TOUCH,
            objtype=mujoco.mjtObj.mjOBJ_SITE,
            objname=site,
        )
    return spec.compile()


def steps_per_second(model: mujoco.MjModel, nstep: int) -> float:
    data = mujoco.MjData(model)
    robot.reset(model, data, "stable")
    t0 = time.perf_counter()
    for _ in range(nstep):
        mujoco.mj_step(model, data)
    return nstep / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=4000)
    ap.add_argument("--rounds", type=int, default=7)
    args = ap.parse_args()
    models = {"plugin": scene.build_model(), "touch": touch_variant()}
    assert models["plugin"].nplugin == 2 and models["touch"].nplugin == 0
    rates = {k: [] for k in models}
    for _ in range(args.rounds):
        for name, m in models.items():
            rates[name].append(steps_per_second(m, args.steps))
    med = {k: float(np.median(v)) for k, v in rates.items()}
    for k, v in med.items():
        print(f"{k:>6}: {v:10.0f} steps/s (median of {args.rounds} x {args.steps})")
    print(f"ratio plugin/touch: {med['plugin'] / med['touch']:.3f} (target >= 0.9)")


if __name__ == "__main__":
    main()
