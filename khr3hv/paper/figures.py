"""The paper's figure analogues, drawn from the reproduction's episodes
(Figs. 3 and 6(f) run their own).

- Fig. 3: the sensor's V_out against static force, plugin against the closed
  form, and its voltages under a periodic force;
- Fig. 4: the four grounds' force and voltage responses around a touchdown,
  with the transit delay tau_n;
- Fig. 5: left and right foot x over an episode on the four grounds;
- Fig. 6(f): the two-channel analyzer on a log in the firmware's format
  beside the same analysis of a simulated run;
- fall rate against the ground's RMS height.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import numpy as np

from khr3hv.paper.runs import PRESETS, Runner, walk_log

WINDOW = (-0.05, 0.6)  # [s] around a touchdown in Fig. 4
IMPACT_TIME = 0.03  # [s] after a touchdown: the landing impact
G = 9.81  # [m/s^2]
BLOCK_MASS = 0.05  # [kg] Fig. 3's block: 0.5 N of the load is its weight


# -- Fig. 3 -----------------------------------------------------------------


def block_model(params):
    """A light block on a rigid floor with the sensor's site under it."""
    import mujoco

    from khr3hv import sensor  # registers the plugin

    spec = mujoco.MjSpec()
    spec.option.timestep = 1e-3
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[1, 1, 0.1])
    body = spec.worldbody.add_body(name="block", pos=[0, 0, 0.0101])
    body.add_freejoint()
    body.add_geom(
        type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.025, 0.02, 0.01], mass=BLOCK_MASS
    )
    body.add_site(
        name="pad", type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.026, 0.021, 0.012]
    )
    sensor.add_flexiforce(spec, name="ff", site="pad", params=params)
    return spec.compile()


def pushed(model, force_of_t: Callable[[float], float], duration: float):
    """(time, sensor outputs...) rows with the block pushed down by f(t) [N]."""
    import mujoco

    data = mujoco.MjData(model)
    rows = []
    while data.time < duration:
        data.xfrc_applied[1, 2] = -force_of_t(data.time)
        mujoco.mj_step(model, data)
        rows.append([data.time, *data.sensordata])
    return np.array(rows)


def fig3(path: Path, points: int = 21) -> dict:
    """Draw Fig. 3 into path; the largest |V_out sim - closed form| [V]."""
    from khr3hv import sensor

    plt = _pyplot()
    params = sensor.preset(sensor.DEFAULT_PRESET)
    model = block_model(params)
    iv, isens, iforce = (
        1 + sensor.OUTPUTS.index(n) for n in ("V_out", "V_sensor", "f_press")
    )
    forces = np.linspace(0, 20 - BLOCK_MASS * 9.81, points)
    sim = np.array([pushed(model, lambda t, f=f: f, 0.3)[-1] for f in forces])
    grid = np.linspace(0, 20, 400)
    ss = sensor.steady_state(params, grid)
    half = 10.0 - BLOCK_MASS * 4.905
    period = pushed(model, lambda t: half * (1 - np.cos(2 * np.pi * t)), 3.0)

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
    _save(fig, path, 110)
    err = np.abs(sim[:, iv] - sensor.steady_state(params, sim[:, iforce])["V_out"])
    return {"max_error_v": float(err.max()), "v_out_20n": float(ss["V_out"][-1])}


# -- Figs. 4 and 5: the four grounds -----------------------------------------


def touchdown_windows(result) -> dict:
    """Every completed step's touchdown (khr3hv.episode's rule: the swing
    foot's first contact after a real lift) of every episode: the pad force
    and V_out at each control tick (the metric's, before the ADC) from
    WINDOW[0] to WINDOW[1] around it, and its transit delay tau_n [s] (nan:
    none measured)."""
    tr = result.trace
    t = tr["time"]
    period = float(t[1] - t[0])
    lo, hi = round(WINDOW[0] / period), round(WINDOW[1] / period)
    force, volts, delays = [], [], []
    for i, steps in enumerate(result.steps):
        # on the bumps only, for the non-smooth grounds
        flat = result.terrains[i].get("flat_start") or -math.inf
        for j, td, d in steps:
            k = round(td / period)
            if k + lo < 0 or k + hi > len(t) or tr["foot_x"][k, i, int(j)] <= flat:
                continue
            force.append(tr["f_press"][k + lo : k + hi, i, int(j)])
            volts.append(tr["v_out"][k + lo : k + hi, i, int(j)])
            delays.append(d)
    from khr3hv.episode import metric_v_ref

    return {
        "t": np.arange(lo, hi) * period,
        "force": np.array(force).reshape(-1, hi - lo),
        "volts": np.array(volts).reshape(-1, hi - lo),
        "delays": np.array(delays, float),
        "v_ref": metric_v_ref(result.config.controller_config),
    }


def fig4(path: Path, runs: dict) -> dict:
    """Draw Fig. 4 into path; per ground: touchdowns, mean tau_n [s], median
    impact force [N] (the peak within IMPACT_TIME) and median time until the
    foot carries half the robot's weight after the impact [s]."""
    from khr3hv import robot

    plt = _pyplot()
    fig, (a, b) = plt.subplots(2, 1, figsize=(8, 6.5), sharex=True)
    stats = {}
    for name in PRESETS:
        w = touchdown_windows(runs[name, "none"])
        n = len(w["force"])
        if n == 0:
            stats[name] = {"touchdowns": 0}
            continue
        t = w["t"]
        f_med = np.median(w["force"], axis=0)
        impact = w["force"][:, (t >= 0) & (t <= IMPACT_TIME)].max(axis=1)
        # the weight arrives after the impact: first tick past it with half
        load = w["force"] >= 0.5 * robot.MASS * G
        load[:, t <= IMPACT_TIME] = False
        carried = load.any(axis=1)
        t_load = t[np.argmax(load, axis=1)][carried]
        tau = w["delays"][np.isfinite(w["delays"])]
        tau_mean = float(np.mean(tau)) if len(tau) else math.nan
        stats[name] = {
            "touchdowns": n,
            "tau_n_s": tau_mean,
            "impact_n": float(np.median(impact)),
            "half_weight_s": float(np.median(t_load)) if len(t_load) else math.nan,
        }
        (line,) = a.plot(t * 1e3, f_med, lw=1.5, label=f"{name} ({n} touchdowns)")
        q1, q3 = np.percentile(w["force"], [25, 75], axis=0)
        a.fill_between(t * 1e3, q1, q3, color=line.get_color(), alpha=0.15, lw=0)
        b.plot(t * 1e3, np.median(w["volts"], axis=0), color=line.get_color(), lw=1.5)
        if math.isfinite(tau_mean):
            for ax in (a, b):
                ax.axvline(tau_mean * 1e3, color=line.get_color(), ls=":", lw=1)
    a.axhline(0.5 * robot.MASS * G, color="0.4", ls="--", lw=0.8)
    a.text(WINDOW[0] * 1e3, 0.5 * robot.MASS * G + 0.3, "half the weight", fontsize=8)
    b.axhline(w["v_ref"], color="k", ls="--", lw=0.8, label="V_REF")
    a.set_ylabel("pad force f_press [N]")
    a.set_title("touchdown of the swing foot: median, 25-75 % shaded", fontsize=10)
    a.legend(fontsize=8, loc="lower right")
    b.set_ylabel("V_out [V]")
    b.set_xlabel("time from touchdown [ms] (dotted: mean transit delay tau_n)")
    b.legend(fontsize=8, loc="lower right")
    for ax in (a, b):
        ax.grid(alpha=0.3)
    fig.suptitle("force responses on the four grounds (cf. paper Fig. 4), table2")
    fig.tight_layout()
    _save(fig, path, 110)
    return stats


def fig5(path: Path, runs: dict, seed: int = 0, balance: str = "none") -> dict:
    """Draw Fig. 5 (foot x of episode `seed` on each ground) into path."""
    plt = _pyplot()
    fig, axes = plt.subplots(4, 1, figsize=(8, 9), sharex=True)
    out = {}
    for ax, name in zip(axes, PRESETS, strict=True):
        r = runs[name, balance]
        t, x = r.trace["time"], r.trace["foot_x"][:, seed]
        ax.plot(t, 1e3 * x[:, 0], label="left foot")
        ax.plot(t, 1e3 * x[:, 1], label="right foot")
        if name.startswith("non-smooth"):
            flat = 1e3 * r.terrains[seed].get("flat_start", math.nan)
            ax.axhline(flat, color="0.5", lw=0.8, ls=":", label="bumps begin")
        m = r.per_episode()[seed]
        out[name] = m
        fell = f", fell at {m['fall_time_s']:.1f} s" if m["fell"] else ""
        ax.set_title(
            f"{name}: {m['steps']} steps, {1e3 * m['distance_m']:.0f} mm{fell}",
            fontsize=10,
        )
        ax.set_ylabel("x [mm]")
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper left")
    axes[2].legend(loc="upper left")
    axes[-1].set_xlabel("time [s]")
    ctl = r.config.controller
    layer = " + IMU balance" if balance == "imu" else ""
    fig.suptitle(f"{ctl}{layer}, seed {seed}: foot positions (cf. paper Fig. 5)")
    fig.tight_layout()
    _save(fig, path, 110)
    return out


# -- Fig. 6(f) ----------------------------------------------------------------

FIRMWARE_BANNER = (
    "# khr3hv-analyzer 1 rate_hz=100 adc_bits=10 adc_ref_v=5.0 supply_v=5.0 "
    "rm_ohm=100000"
)


def firmware_rows(result, t0_us: int = 0, sim: int = 0) -> list[str]:
    """A traced episode's ADC counts as the analyzer firmware streams them:
    the banner, the header, then "micros,count,count" rows."""
    tr = result.trace
    t_us = (t0_us + np.rint(tr["time"] * 1e6).astype(np.int64)) % (1 << 32)
    rows = [
        f"{t},{a},{b}" for t, (a, b) in zip(t_us, tr["adc_counts"][:, sim], strict=True)
    ]
    return [FIRMWARE_BANNER, "t_us,adc_l,adc_r", *rows]


def fig6f(path: Path, out_dir: Path, runner: Runner) -> dict:
    """Write a synthetic log (seed 1) in the firmware's format into out_dir,
    read it back through the analyzer, and draw it above the same analysis
    of a simulated run (seed 0)."""
    from khr3hv import hardware

    log_path = out_dir / "analyzer_log_synthetic.csv"
    walk = walk_log(runner, 1)
    lines = [
        "# SYNTHETIC log made by `khr3hv reproduce`, not a measurement: a",
        "# simulated 10 s table2 walk on smooth-soft ground (seed 1), 2 mV noise",
        *firmware_rows(walk),
    ]
    log_path.write_text("\n".join(lines) + "\n", encoding="ascii")
    sim = walk_log(runner, 0)
    npz = out_dir / "sim_trace.npz"
    hardware.save_trace(sim, npz)
    items = []
    for p in (log_path, npz):
        log = hardware.load(p)
        items.append((log, hardware.analyze(log)))
    hardware.plot(items, path)
    (real, a_real), (_, a_sim) = items
    return {
        "log": a_real.summary(),
        "sim": a_sim.summary(),
        "sim_metrics": sim.per_episode()[0],
    }


# -- roughness ------------------------------------------------------------------


def fig_roughness(
    path: Path,
    amps,
    rate: dict,
    seeds: int,
    duration: float,
    preset: str = "non-smooth-hard",
) -> None:
    """Draw the fall rate (rate: (controller, balance) -> rates at amps [mm])."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.5, 3.8))
    marks = {"table2": "o-", "open-loop": "s--"}
    others = iter(("^-.", "v:", "D-.", "P:") * 4)  # installed controllers
    for c in dict.fromkeys(c for c, _ in rate):
        marks.setdefault(c, next(others))
    for (ctl, bal), r in rate.items():
        label = ctl + (" + IMU balance" if bal == "imu" else "")
        (line,) = ax.plot(amps, 100 * np.array(r), marks[ctl], label=label)
        if bal == "none":
            line.set_markerfacecolor("none")
    ax.set_xlabel("RMS height of the ground [mm] (correlation length 3 cm)")
    ax.set_ylabel(f"episodes fallen in {duration:g} s [%]")
    ax.set_ylim(-5, 105)
    ax.set_title(f"{preset} height field, {seeds} seeds per point")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    _save(fig, path, 120)


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path, dpi: int) -> None:
    import matplotlib.pyplot as plt

    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
