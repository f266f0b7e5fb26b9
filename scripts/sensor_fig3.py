"""The paper's Fig. 3 analogues for the default FlexiForce preset, simulated.

(a) readout voltage V_out against static force 0..20 N: a block pressed onto
    the floor with a known force, V_out read once the sensor has settled,
    beside the closed-form static response;
(b) the transduced voltages over time under a periodic 0..20 N force.

Usage: python scripts/sensor_fig3.py [--out docs/sensor_fig3.png]
"""

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import mujoco
import numpy as np

import khr3hv  # noqa: F401  (registers the plugin)
from khr3hv import sensor

MASS = 0.05  # [kg] a light foot-sized block: 0.5 N of the load is its weight


def block_model(params: sensor.SensorParams) -> mujoco.MjModel:
    spec = mujoco.MjSpec()
    spec.option.timestep = 1e-3
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[1, 1, 0.1])
    body = spec.worldbody.add_body(name="block", pos=[0, 0, 0.0101])
    body.add_freejoint()
    body.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.025, 0.02, 0.01], mass=MASS)
    body.add_site(
        name="pad", type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.026, 0.021, 0.012]
    )
    sensor.add_flexiforce(spec, name="ff", site="pad", params=params)
    return spec.compile()


def pushed(model, force_of_t, duration):
    data = mujoco.MjData(model)
    rows = []
    while data.time < duration:
        data.xfrc_applied[1, 2] = -force_of_t(data.time)
        mujoco.mj_step(model, data)
        rows.append([data.time, *data.sensordata])
    return np.array(rows)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("docs/sensor_fig3.png"))
    args = ap.parse_args()
    params = sensor.preset(sensor.DEFAULT_PRESET)
    model = block_model(params)
    iv = 1 + sensor.OUTPUTS.index("V_out")
    isens = 1 + sensor.OUTPUTS.index("V_sensor")
    iforce = 1 + sensor.OUTPUTS.index("f_press")

    forces = np.linspace(0, 20 - MASS * 9.81, 21)
    sim = [pushed(model, lambda t, f=f: f, 0.3)[-1] for f in forces]
    sim = np.array(sim)
    grid = np.linspace(0, 20, 400)
    ss = sensor.steady_state(params, grid)

    period = pushed(
        model, lambda t: (10.0 - MASS * 4.905) * (1 - np.cos(2 * np.pi * 1.0 * t)), 3.0
    )

    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4))
    a.plot(grid, ss["V_out"], "k-", lw=1, label="closed form, eqs. (1)-(3)")
    a.plot(sim[:, iforce], sim[:, iv], "o", ms=4, label="simulated (plugin)")
    a.set_xlabel("static force f_press [N]")
    a.set_ylabel("readout V_out [V]")
    a.set_title("(a) readout voltage against static force")
    a.grid(alpha=0.3)
    a.legend()
    b.plot(period[:, 0], period[:, iv], label="V_out (divider)")
    b.plot(period[:, 0], period[:, isens], label="V_sensor = I R")
    b2 = b.twinx()
    b2.plot(period[:, 0], period[:, iforce], "k:", lw=1, label="f_press")
    b2.set_ylabel("f_press [N]")
    b.set_xlabel("time [s]")
    b.set_ylabel("voltage [V]")
    b.set_title("(b) transduced voltage under a periodic 0-20 N force (1 Hz)")
    b.grid(alpha=0.3)
    b.legend(loc="upper left")
    fig.suptitle(f"FlexiForce preset {sensor.DEFAULT_PRESET!r}")
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    err = np.max(
        np.abs(sim[:, iv] - sensor.steady_state(params, sim[:, iforce])["V_out"])
    )
    print(f"wrote {args.out}; max |V_out sim - closed form| over 0..20 N: {err:.2e} V")


if __name__ == "__main__":
    main()
