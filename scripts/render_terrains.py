"""Render the terrain presets' height maps side by side into docs/terrains.png.

Heights come from ray casts on the compiled ground, so the image shows what
the robot stands on.
"""

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from khr3hv import terrains as T  # noqa: E402

PAPER = ["smooth-hard", "smooth-soft", "non-smooth-hard", "non-smooth-soft"]
OTHERS = ["rough-large", "stairs-up", "obstacles", "slope-5deg"]


def height_map(terrain, x, y):
    # the geometry alone: a compliant ground's spring rides on the feet
    spec = mujoco.MjSpec()
    T.replace(terrain, stiffness=None).add_to(spec)
    m = spec.compile()
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    geomid = np.zeros(1, np.int32)
    down = np.array([0.0, 0.0, -1.0])
    z = np.full((len(y), len(x)), np.nan)
    for i, yi in enumerate(y):
        for j, xj in enumerate(x):
            dist = mujoco.mj_ray(
                m, d, np.array([xj, yi, 1.0]), down, None, 1, -1, geomid
            )
            if dist >= 0:
                z[i, j] = 1.0 - dist
    return z


def label(t):
    k = (
        "rigid"
        if t.stiffness is None
        else f"k_g={t.stiffness:.3g} N/m, b={t.damping:g}"
    )
    geo = t.kind
    if t.kind == "rough":
        geo += f" rms {t.amplitude * 1e3:g} mm, l {t.correlation_length * 1e2:g} cm"
    return f"{geo}\n{k}"


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument(
        "--out", default=str(Path(__file__).parents[1] / "docs" / "terrains.png")
    )
    ap.add_argument("--cell", type=float, default=0.004, help="pixel size [m]")
    args = ap.parse_args()
    # the walking region: +x from the origin, feet at y = +-0.045
    x = np.arange(-0.1, 1.0, args.cell)
    y = np.arange(-0.12, 0.12, args.cell)
    rows = [PAPER, OTHERS]
    fig, axes = plt.subplots(4, 2, figsize=(13, 8.5), constrained_layout=True)
    for col, names in enumerate(rows):
        for r, name in enumerate(names):
            t = T.preset(name)
            z = height_map(t, x, y) * 1e3
            ax = axes[r, col]
            lim = max(np.nanmax(np.abs(z)), 1.0)
            im = ax.imshow(
                z,
                origin="lower",
                extent=[x[0], x[-1], y[0], y[-1]],
                cmap="terrain",
                vmin=-lim if t.kind != "steps" else 0,
                vmax=lim,
            )
            for yf in (0.045, -0.045):
                ax.axhline(yf, color="k", lw=0.5, ls=":")
            ax.set_title(f"{name}: {label(t)}", fontsize=8)
            ax.set_xlabel("x [m]", fontsize=7)
            ax.set_ylabel("y [m]", fontsize=7)
            ax.tick_params(labelsize=6)
            fig.colorbar(im, ax=ax, shrink=0.8, label="z [mm]")
    fig.suptitle(
        "khr3hv terrain presets, the first metre (dotted: foot tracks; a "
        "compliant ground's spring k_g rides under each sole)",
        fontsize=9,
    )
    fig.savefig(args.out, dpi=110)
    print(args.out)


if __name__ == "__main__":
    main()
