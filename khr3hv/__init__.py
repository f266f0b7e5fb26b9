"""khr3hv: the Kondo KHR-3HV biped on soft, uneven ground, driven by FlexiForce
foot sensors, simulated with MuJoCo.

The `khr3hv.flexiforce` sensor plugin is registered with MuJoCo on first use,
not at import (`khr3hv --help` needs no MuJoCo): by khr3hv.sensor and
khr3hv.scene, whose models name it, or by plugin_library() before loading
the package's MJCF some other way.
"""

from importlib.metadata import PackageNotFoundError, version

from khr3hv._native import PLUGIN_NAME, plugin_library

try:
    __version__ = version("khr3hv")
except PackageNotFoundError:  # pragma: no cover - running from a bare tree
    __version__ = "0.0.0"

__all__ = ["PLUGIN_NAME", "__version__", "plugin_library"]
