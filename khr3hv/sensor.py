"""The FlexiForce transducer: parameters, presets and MjSpec helpers.

The physics runs in the native `khr3hv.flexiforce` plugin (docs/sensor.md). This
module holds the typed parameters (the plugin's config keys, SI units), named
presets, a helper that puts a sensor on a site of an MjSpec, and the closed-form
static response (eqs. 1-3 at rest) that tests and figures compare against.
"""

from __future__ import annotations

import dataclasses
import math
import sys
from dataclasses import dataclass

import mujoco
import numpy as np

from khr3hv._native import (
    DEFAULT_PRESET,
    PLUGIN_NAME,
    plugin_circuits,
    plugin_keys,
    plugin_limits,
)

# Order of the plugin's outputs in sensordata.
OUTPUTS = ("f_press", "z", "sigma", "R", "V_sensor", "V_out", "saturated")
OUTPUT_UNITS = ("N", "m", "Pa", "Ohm", "V", "V", "1")
NOUT = len(OUTPUTS)
CIRCUITS = plugin_circuits()  # ("divider", "inverting"), from the plugin

# Limits on eq. (1) that keep the plugin's integrator cheap, checked at F_REF
# (the stiffest, least damped point of any load up to it), read from the
# plugin, which checks them too. A faster film needs sub-steps below 1 ns at
# a 1 ms step; a less damped one rings for thousands of periods after each
# load change. F_REF [N], OMEGA_MAX: natural frequency at F_REF [rad/s],
# ZETA_MIN: damping ratio at F_REF.
F_REF, OMEGA_MAX, ZETA_MIN = plugin_limits()
# The plugin's keys: name -> (default, 0 allowed, circuit). SensorParams'
# defaults are these (the plugin uses them for a key left out of the MJCF).
_KEYS = plugin_keys()
_DEFAULT = {k: v[0] for k, v in _KEYS.items()}
# the keys that only one readout circuit has
_CIRCUIT_KEYS = {
    c: tuple(k for k, v in _KEYS.items() if v[2] == i) for i, c in enumerate(CIRCUITS)
}


def stiffness_at(ks: float, kn: float, force: float) -> float:
    """ks + 3 kn z^2 at the static deflection under `force` [N], as the plugin
    computes it: Newton on ks z + kn z^3 = force from above."""
    z = force / ks
    if kn > 0:
        z = min(z, math.cbrt(force / kn))
    for _ in range(200):
        dz = (ks * z + kn * z * z * z - force) / (ks + 3 * kn * z * z)
        z -= dz
        if not abs(dz) > 1e-15 * z:
            break
    return ks + 3 * kn * z * z


@dataclass(kw_only=True, frozen=True)
class SensorParams:
    """Config of one `khr3hv.flexiforce` sensor. Defaults: an A201 in the
    KHR-3HV foot, the plugin's own (its key table in flexiforce.c); the
    reason for each number is in docs/sensor.md."""

    # seismic mass [kg]: the active disc's mass
    ms: float = _DEFAULT["ms"]
    # damping [N s/m]: damping ratio ~0.7
    bs: float = _DEFAULT["bs"]
    # linear stiffness [N/m]: ~2 um at 20 N
    ks: float = _DEFAULT["ks"]
    # cubic stiffness [N/m^3]: ~20 % of the force at 20 N
    kn: float = _DEFAULT["kn"]
    # Young's modulus [Pa]: PET, 3.2-5.0 GPa
    young: float = _DEFAULT["young"]
    # L [m]: A201 sensing diameter
    length: float = _DEFAULT["length"]
    # W [m]: A201 width
    width: float = _DEFAULT["width"]
    # H [m]: A201 thickness
    height: float = _DEFAULT["height"]
    # piezoresistive coefficient [1/Pa]: R falls 70 % at 20 N
    pi: float = _DEFAULT["pi"]
    # stress-free resistance [Ohm]: datasheet "> 1 MOhm"
    r0: float = _DEFAULT["r0"]
    # resistance floor [Ohm]: saturation below it
    rmin: float = _DEFAULT["rmin"]
    # drive current I [A]: V_sensor = 1 V unloaded
    current: float = _DEFAULT["current"]
    # readout: "divider" or "inverting"
    circuit: str = CIRCUITS[0]
    # divider supply [V]: Arduino 5 V
    supply: float = _DEFAULT["supply"]
    # divider measuring resistor [Ohm]
    rm: float = _DEFAULT["rm"]
    # inverting drive voltage magnitude [V]: Tekscan 0.25-1.25 V
    vt: float = _DEFAULT["vt"]
    # inverting feedback resistor [Ohm]: Tekscan 1k-100k
    rf: float = _DEFAULT["rf"]

    def __post_init__(self) -> None:
        if self.circuit not in CIRCUITS:
            raise ValueError(
                f"sensor field 'circuit' is {self.circuit!r}; allowed: {CIRCUITS}"
            )
        for f in dataclasses.fields(self):
            if f.name == "circuit":
                continue
            x = getattr(self, f.name)
            if isinstance(x, bool) or not isinstance(x, int | float):
                raise ValueError(f"sensor field {f.name!r} must be a number, got {x!r}")
            zero_ok = _KEYS[f.name][1]
            rng = "[0, inf)" if zero_ok else "(0, inf)"
            if not math.isfinite(x) or (x < 0 if zero_ok else x <= 0):
                raise ValueError(
                    f"sensor field {f.name!r} = {x!r} is out of range; allowed {rng}"
                )
            if 0 < abs(x) < sys.float_info.min:
                # the plugin's strtod refuses a subnormal too (ERANGE)
                raise ValueError(
                    f"sensor field {f.name!r} = {x!r} is out of range: below the "
                    f"smallest normal double {sys.float_info.min:g}; allowed {rng}"
                )
        if self.rmin >= self.r0:
            raise ValueError(
                f"sensor field 'rmin' = {self.rmin!r} must be below r0 = {self.r0!r}"
                "; allowed range (0, r0)"
            )
        self._check_dynamics()

    def _check_dynamics(self) -> None:
        k = stiffness_at(self.ks, self.kn, F_REF)
        omega = math.sqrt(k / self.ms)
        if not omega <= OMEGA_MAX:
            kmax = OMEGA_MAX**2 * self.ms
            if self.ks < kmax:
                z = 3 * F_REF / (2 * self.ks + kmax)  # where ks + 3 kn z^2 = kmax
                other = f"'kn' <= {(kmax - self.ks) / (3 * z * z):.6g}"
            else:
                other = f"'ks' <= {kmax:.6g} and 'kn' = 0"
            raise ValueError(
                f"sensor fields 'ms' = {self.ms!r}, 'ks' = {self.ks!r}, 'kn' = "
                f"{self.kn!r} give a natural frequency sqrt((ks + 3 kn z^2) / ms) "
                f"of {omega:.6g} rad/s at {F_REF:g} N; allowed at most "
                f"{OMEGA_MAX:g} rad/s: 'ms' >= {k / OMEGA_MAX**2:.6g}, or with "
                f"this ms {other}"
            )
        root = math.sqrt(self.ms) * math.sqrt(k)  # not sqrt(ms k): no overflow
        bmin = 2 * ZETA_MIN * root
        if not self.bs >= bmin:
            raise ValueError(
                f"sensor field 'bs' = {self.bs!r} gives a damping ratio "
                f"bs / (2 sqrt(ms (ks + 3 kn z^2))) of "
                f"{self.bs / (2 * root):.6g} at {F_REF:g} N; "
                f"allowed at least {ZETA_MIN:g}: with these ms, ks, kn the "
                f"allowed range of 'bs' is [{bmin:.6g}, inf)"
            )

    def replace(self, **changes) -> SensorParams:
        unknown = set(changes) - {f.name for f in dataclasses.fields(self)}
        if unknown:
            raise ValueError(
                f"unknown sensor field(s) {sorted(unknown)}; allowed: "
                f"{[f.name for f in dataclasses.fields(self)]}"
            )
        return dataclasses.replace(self, **changes)

    def config(self) -> dict[str, str]:
        """The plugin config: every key that applies to this circuit."""
        other = _CIRCUIT_KEYS[CIRCUITS[1 - CIRCUITS.index(self.circuit)]]
        return {
            f.name: (v if isinstance(v := getattr(self, f.name), str) else repr(v))
            for f in dataclasses.fields(self)
            if f.name not in other
        }

    @property
    def natural_frequency(self) -> float:
        """Small-load natural frequency sqrt(ks/ms) [rad/s]."""
        return math.sqrt(self.ks / self.ms)

    @property
    def damping_ratio(self) -> float:
        return self.bs / (2 * math.sqrt(self.ks * self.ms))


PRESETS: dict[str, SensorParams] = {
    DEFAULT_PRESET: SensorParams(),  # "a201-khr3hv"
    # Same sensor read by Tekscan's inverting amplifier.
    "a201-khr3hv-inverting": SensorParams(circuit="inverting"),
}


def preset(name: str) -> SensorParams:
    try:
        return PRESETS[name]
    except KeyError:
        raise ValueError(
            f"unknown sensor preset {name!r}; allowed: {sorted(PRESETS)}"
        ) from None


def add_flexiforce(
    spec: mujoco.MjSpec,
    *,
    name: str,
    site: str,
    params: SensorParams | None = None,
) -> mujoco.MjsSensor:
    """Add a `khr3hv.flexiforce` sensor named `name` on `site` to `spec`.

    The plugin instance is named `name + "_plugin"`; the sensor refers to the
    site through objtype/objname, so an MjSpec attach with a prefix works.
    """
    params = params or SensorParams()
    spec.activate_plugin(PLUGIN_NAME)
    inst = spec.add_plugin(name=f"{name}_plugin", plugin_name=PLUGIN_NAME, active=True)
    inst.config = params.config()
    sensor = spec.add_sensor(
        name=name,
        type=mujoco.mjtSensor.mjSENS_PLUGIN,
        objtype=mujoco.mjtObj.mjOBJ_SITE,
        objname=site,
    )
    sensor.plugin.name = inst.name
    sensor.plugin.active = True
    return sensor


def deflection(params: SensorParams, force) -> np.ndarray:
    """Static deflection z [m]: the real root of ks z + kn z^3 = force."""
    f = np.asarray(force, dtype=float)
    if params.kn == 0:
        return f / params.ks
    # Cardano for the depressed cubic z^3 + p z - q = 0 with p > 0 (one real root)
    p = params.ks / params.kn
    q = f / params.kn
    s = np.sqrt((q / 2) ** 2 + (p / 3) ** 3)
    return np.cbrt(q / 2 + s) + np.cbrt(q / 2 - s)


def readout(params: SensorParams, z, force=0.0) -> dict[str, np.ndarray]:
    """Eqs. (2)-(3) and the readout circuit for a deflection z, as the plugin
    computes them: each output of OUTPUTS by name."""
    z = np.asarray(z, dtype=float)
    L = params.length
    sigma = (
        96 / 5 * params.height * params.width * params.young / L**4 * (z * z - L * z)
    )
    r = params.r0 * (1 + params.pi * sigma)
    saturated = r < params.rmin
    r = np.where(saturated, params.rmin, r)
    if params.circuit == "divider":
        vout = params.supply * params.rm / (params.rm + r)
    else:
        vout = params.vt * params.rf / r
    return {
        "f_press": np.broadcast_to(np.asarray(force, dtype=float), z.shape).copy(),
        "z": z,
        "sigma": sigma,
        "R": r,
        "V_sensor": params.current * r,
        "V_out": vout,
        "saturated": saturated.astype(float),
    }


def steady_state(params: SensorParams, force) -> dict[str, np.ndarray]:
    """Every output at rest under a constant force [N]."""
    return readout(params, deflection(params, force), force)


def saturation_force(params: SensorParams) -> float:
    """The static force [N] above which R reaches its floor rmin."""
    from scipy.optimize import brentq

    def excess(f: float) -> float:
        return float(steady_state(params, f)["R"][()]) - params.rmin * (1 + 1e-12)

    hi = 1.0
    while excess(hi) > 0:
        hi *= 2
        if hi > 1e9:
            return math.inf
    return brentq(excess, 0.0, hi, xtol=1e-9)
