"""Builds the khr3hv.flexiforce MuJoCo sensor plugin with the package.

The plugin is a plain shared library that MuJoCo loads with
mj_loadPluginLibrary; it is built as an extension so that setuptools compiles
it for regular and editable installs alike. Linux and macOS only.
"""

import glob
import os
import sys

import mujoco
from setuptools import Extension, setup

_MJ = os.path.dirname(mujoco.__file__)

if sys.platform.startswith("linux"):
    _LIBS = glob.glob(os.path.join(_MJ, "libmujoco.so.*"))
    if not _LIBS:
        raise RuntimeError(f"no MuJoCo shared library next to {mujoco.__file__}")
    _LIB = os.path.basename(_LIBS[0])
    # Linked by file name; at run time the library that `import mujoco`
    # loaded is matched by its soname, the rpath is a fallback.
    _LINK = [f"-L{_MJ}", f"-l:{_LIB}", "-Wl,-rpath,$ORIGIN/../mujoco"]
elif sys.platform == "darwin":
    # Not linked: the wheel's libmujoco names itself by a mujoco.framework
    # path that the wheel does not hold, and an editable install has no
    # rpath to the run-time mujoco. The plugin only ever loads into a process
    # that has loaded libmujoco, so its symbols bind to that copy at load time.
    _LINK = ["-undefined", "dynamic_lookup"]
else:
    sys.exit(f"error: khr3hv builds on Linux and macOS only, not {sys.platform}")

setup(
    ext_modules=[
        Extension(
            "khr3hv._flexiforce",
            sources=["khr3hv/_plugin/flexiforce.c"],
            include_dirs=[os.path.join(_MJ, "include")],
            libraries=["m"],
            extra_compile_args=["-O2", "-std=c11", "-Wall", "-Wextra"],
            extra_link_args=_LINK,
        )
    ]
)
