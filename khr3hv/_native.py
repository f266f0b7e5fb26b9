"""Finds and registers the compiled khr3hv.flexiforce plugin, once, on first
use: importing this module loads no MuJoCo."""

import ctypes
import functools
import importlib.machinery
from pathlib import Path

PLUGIN_NAME = "khr3hv.flexiforce"
# the sensor preset that is the plugin's own defaults (khr3hv.sensor.PRESETS),
# named here so that khr3hv.config reads it without MuJoCo
DEFAULT_PRESET = "a201-khr3hv"


@functools.cache
def plugin_library() -> Path:
    """Load the plugin library into MuJoCo (idempotent); return its path."""
    import mujoco

    here = Path(__file__).parent
    for suffix in importlib.machinery.EXTENSION_SUFFIXES:
        path = here / f"_flexiforce{suffix}"
        if path.exists():
            break
    else:
        raise ImportError(
            f"the {PLUGIN_NAME} plugin library is not built next to {here}; "
            "reinstall the package (pip install .) with a C compiler available"
        )
    mujoco.mj_loadPluginLibrary(str(path))
    return path


@functools.cache
def _lib() -> ctypes.CDLL:
    return ctypes.CDLL(str(plugin_library()))


@functools.cache
def plugin_keys() -> dict[str, tuple[float, bool, int]]:
    """The plugin's numeric config keys: name -> (default, 0 allowed,
    circuit index or -1 for any), from its own table."""
    lib = _lib()
    lib.khr3hv_flexiforce_key.restype = ctypes.c_char_p
    out = {}
    for i in range(lib.khr3hv_flexiforce_nkey()):
        d, inc, c = ctypes.c_double(), ctypes.c_int(), ctypes.c_int()
        key = lib.khr3hv_flexiforce_key(
            i, ctypes.byref(d), ctypes.byref(inc), ctypes.byref(c)
        )
        out[key.decode()] = (d.value, bool(inc.value), c.value)
    return out


@functools.cache
def plugin_circuits() -> tuple[str, ...]:
    """The readout circuits' names, in the plugin's order (the first is its
    default)."""
    f = _lib().khr3hv_flexiforce_circuit
    f.restype = ctypes.c_char_p
    names, i = [], 0
    while (name := f(i)) is not None:
        names.append(name.decode())
        i += 1
    return tuple(names)


@functools.cache
def plugin_limits() -> tuple[float, float, float]:
    """(F_REF [N], OMEGA_MAX [rad/s], ZETA_MIN): the plugin's limits on the
    film dynamics."""
    vals = [ctypes.c_double() for _ in range(3)]
    _lib().khr3hv_flexiforce_limits(*(ctypes.byref(v) for v in vals))
    return tuple(v.value for v in vals)
