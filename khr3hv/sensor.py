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
from khr3hv.fields import ConfigError, Limit, check, field, limits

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


def _key(name: str, unit: str, help: str) -> float:
    """A SensorParams field: the plugin key's default and its range."""
    zero_ok = _KEYS[name][1]
    lim = Limit(float, 0.0, None, lo_open=not zero_ok, unit=unit, help=help)
    return field(_DEFAULT[name], lim)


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

    ms: float = _key("ms", "kg", "seismic mass: the active disc's mass")
    bs: float = _key("bs", "N s/m", "damping: damping ratio ~0.7")
    ks: float = _key("ks", "N/m", "linear stiffness: ~2 um at 20 N")
    kn: float = _key("kn", "N/m^3", "cubic stiffness: ~20 % of the force at 20 N")
    young: float = _key("young", "Pa", "Young's modulus: PET, 3.2-5.0 GPa")
    length: float = _key("length", "m", "length L: A201 sensing diameter")
    width: float = _key("width", "m", "width W: A201 width")
    height: float = _key("height", "m", "thickness H: A201 thickness")
    pi: float = _key("pi", "1/Pa", "piezoresistive coefficient: R falls 70 % at 20 N")
    r0: float = _key("r0", "Ohm", 'stress-free resistance: datasheet "> 1 MOhm"')
    rmin: float = _key("rmin", "Ohm", "resistance floor: saturation below it")
    current: float = _key("current", "A", "drive current I: V_sensor = 1 V unloaded")
    circuit: str = field(
        CIRCUITS[0], Limit(str, choices=CIRCUITS, help="readout circuit")
    )
    supply: float = _key("supply", "V", "divider supply: Arduino 5 V")
    rm: float = _key("rm", "Ohm", "divider measuring resistor")
    vt: float = _key(
        "vt", "V", "inverting drive voltage magnitude: Tekscan 0.25-1.25 V"
    )
    rf: float = _key("rf", "Ohm", "inverting feedback resistor: Tekscan 1k-100k")

    def __post_init__(self) -> None:
        check(self)
        for f in dataclasses.fields(self):
            x = getattr(self, f.name)
            if f.name != "circuit" and 0 < abs(x) < sys.float_info.min:
                # the plugin's strtod refuses a subnormal too (ERANGE)
                raise ConfigError(
                    f"{f.name} = {x!r} is out of range: below the smallest normal "
                    f"double {sys.float_info.min:g}; must be "
                    f"{limits(self)[f.name].words()}"
                )
        if self.rmin >= self.r0:
            raise ConfigError(
                f"rmin = {self.rmin!r} is out of range: must be in (0, r0) Ohm, "
                f"below r0 = {self.r0!r}"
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
            raise ConfigError(
                f"ms = {self.ms!r} is out of range with ks = {self.ks!r}, kn = "
                f"{self.kn!r}: they give a natural frequency "
                f"sqrt((ks + 3 kn z^2) / ms) of {omega:.6g} rad/s at {F_REF:g} N; "
                "allowed at most "
                f"{OMEGA_MAX:g} rad/s: 'ms' >= {k / OMEGA_MAX**2:.6g}, or with "
                f"this ms {other}"
            )
        root = math.sqrt(self.ms) * math.sqrt(k)  # not sqrt(ms k): no overflow
        bmin = 2 * ZETA_MIN * root
        if not self.bs >= bmin:
            raise ConfigError(
                f"bs = {self.bs!r} is out of range: it gives a damping ratio "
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
