"""Builds the khr3hv.flexiforce MuJoCo sensor plugin with the package.

The plugin is a plain shared library that MuJoCo loads with
mj_loadPluginLibrary; it is built as an extension so that setuptools compiles
it for regular and editable installs alike.
"""

import glob
import os

import mujoco
from setuptools import Extension, setup

_MJ = os.path.dirname(mujoco.__file__)
_LIBS = glob.glob(os.path.join(_MJ, "libmujoco.so.*")) + glob.glob(
    os.path.join(_MJ, "libmujoco.*.dylib")
)
if not _LIBS:
    raise RuntimeError(f"no MuJoCo shared library next to {mujoco.__file__}")
_LIB = os.path.basename(_LIBS[0])

setup(
    ext_modules=[
        Extension(
            "khr3hv._flexiforce",
            sources=["khr3hv/_plugin/flexiforce.c"],
            include_dirs=[os.path.join(_MJ, "include")],
            libraries=["m"],
            extra_compile_args=["-O2", "-std=c11", "-Wall", "-Wextra"],
            # Linked by file name; at run time the library that `import mujoco`
            # loaded is matched by its soname, the rpath is a fallback.
            extra_link_args=[
                f"-L{_MJ}",
                f"-l:{_LIB}",
                "-Wl,-rpath,$ORIGIN/../mujoco",
            ],
        )
    ]
)
