"""khr3hv: the Kondo KHR-3HV biped on soft, uneven ground, driven by FlexiForce
foot sensors, simulated with MuJoCo.

Importing the package registers the `khr3hv.flexiforce` sensor plugin.
"""

from importlib.metadata import PackageNotFoundError, version

from khr3hv._native import PLUGIN_NAME, plugin_library

try:
    __version__ = version("khr3hv")
except PackageNotFoundError:  # pragma: no cover - running from a bare tree
    __version__ = "0.0.0"

plugin_library()

__all__ = ["PLUGIN_NAME", "__version__", "plugin_library"]
