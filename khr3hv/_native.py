"""Finds and registers the compiled khr3hv.flexiforce plugin, once."""

import functools
import importlib.machinery
from pathlib import Path

import mujoco

PLUGIN_NAME = "khr3hv.flexiforce"


@functools.cache
def plugin_library() -> Path:
    """Load the plugin library into MuJoCo (idempotent); return its path."""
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
