"""khr3hv: the Kondo KHR-3HV biped on soft, uneven ground, driven by FlexiForce
foot sensors, simulated with MuJoCo.

Importing the package registers the `khr3hv.flexiforce` sensor plugin.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("khr3hv")
except PackageNotFoundError:  # pragma: no cover - running from a bare tree
    __version__ = "0.0.0"

try:
    from khr3hv._native import PLUGIN_NAME, plugin_library
except RuntimeError as e:
    # MuJoCo refuses a bad MUJOCO_GL at import; a command reports it when it
    # first needs MuJoCo (one line, see khr3hv.cli), a library user gets the
    # same error from their own `import mujoco`.
    if "MUJOCO_GL" not in str(e):
        raise
    PLUGIN_NAME = "khr3hv.flexiforce"
else:
    plugin_library()

__all__ = ["PLUGIN_NAME", "__version__", "plugin_library"]
