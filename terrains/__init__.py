"""Ground models for khr3hv: geometry, compliance (k_g [N/m], damping [N s/m])
and friction, as small typed configs with named presets.

    t = khr3hv.terrains.get("non-smooth-soft")   # or a .toml path
    # before spec.compile(); a compliant ground springs the bodies that
    # stand on it (khr3hv.scene.build_spec names the robot's soles)
    t.add_to(spec, feet=["left_sole", "right_sole"])
    t.metadata()

See docs/terrains.md for the definitions and the k_g mapping.
"""

from ._base import (
    CONTACT_SOLIMP,
    CONTACT_SOLREF,
    DESIGN_TIMESTEP,
    GROUND_PRIORITY,
    PREFIX,
    Terrain,
    replace,
)
from ._batch import differing_fields, make_batch
from ._boxes import Flat, Obstacles, Slope, Steps
from ._heightfields import HeightMap, Rough
from ._kinds import (
    KINDS,
    forget_plugins,
    from_dict,
    kind_class,
    kinds,
    plugins,
    register,
)
from ._registry import PRESETS, from_table, get, load_toml, names, preset

__all__ = [
    "CONTACT_SOLIMP",
    "CONTACT_SOLREF",
    "DESIGN_TIMESTEP",
    "GROUND_PRIORITY",
    "KINDS",
    "PREFIX",
    "PRESETS",
    "Flat",
    "HeightMap",
    "Obstacles",
    "Rough",
    "Slope",
    "Steps",
    "Terrain",
    "differing_fields",
    "forget_plugins",
    "from_dict",
    "kind_class",
    "kinds",
    "plugins",
    "register",
    "from_table",
    "get",
    "load_toml",
    "make_batch",
    "names",
    "preset",
    "replace",
]
