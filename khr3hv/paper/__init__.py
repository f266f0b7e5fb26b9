"""The paper's figure analogues and claims, measured in simulation: what
`khr3hv reproduce` runs (docs/paper.md).

- runs: the sizes, the episodes on the four grounds (table2, each with and
  without the IMU balance layer) and the fall rate against the ground's RMS
  height, for table2 and open-loop;
- figures: Figs. 3, 4, 5 and 6(f) and the fall rate against roughness;
- report: everything into one directory, and report.md, each claim of the
  paper beside the value measured here.
"""

from khr3hv.paper.figures import (
    WINDOW,
    fig3,
    fig4,
    fig5,
    fig6f,
    fig_roughness,
    firmware_rows,
    touchdown_windows,
)
from khr3hv.paper.report import FIGURES, report, reproduce
from khr3hv.paper.runs import (
    CONTROLLERS,
    PRESETS,
    SIZES,
    Runner,
    Size,
    combinations,
    gait_config,
    half_rate,
    rough_ground,
    roughness,
)

__all__ = [
    "CONTROLLERS",
    "FIGURES",
    "PRESETS",
    "SIZES",
    "WINDOW",
    "Runner",
    "Size",
    "combinations",
    "fig3",
    "fig4",
    "fig5",
    "fig6f",
    "fig_roughness",
    "firmware_rows",
    "gait_config",
    "half_rate",
    "report",
    "reproduce",
    "rough_ground",
    "roughness",
    "touchdown_windows",
]
