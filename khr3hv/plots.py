"""Matplotlib figures of one run, from the per-tick arrays of
recording.Recorder (or the same arrays read back by `khr3hv inspect`)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

FILES = ("feet.png", "legs_x.png")


def save_new(fig, path: str | Path, dpi: int = 110) -> Path:
    """Save and close fig at path, a file that must not exist yet (never
    overwrites a user's figure: FileExistsError)."""
    import matplotlib.pyplot as plt

    path = Path(path)
    with open(path, "xb") as f:
        fig.savefig(f, dpi=dpi, format=path.suffix.lstrip(".") or "png")
    plt.close(fig)
    return path


def plot_run(
    a: dict[str, np.ndarray], out_dir: str | Path, *, v_ref: float, title: str = ""
) -> list[Path]:
    """Writes feet.png (per foot f_press, V_out, ADC reading with V_REF,
    sensor z) and legs_x.png (left/right foot x, the paper's Fig. 5)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir = Path(out_dir)
    t = a["time"]
    sides = ("left", "right")
    paths = []

    fig, ax = plt.subplots(3, 2, figsize=(11, 7), sharex=True)
    for j, s in enumerate(sides):
        ax[0, j].plot(t, a["f_press"][:, j], lw=1)
        ax[0, j].set_ylabel("f_press [N]")
        ax[0, j].set_title(f"{s} foot")
        ax[1, j].plot(t, a["V_out"][:, j], lw=1, label="V_out")
        ax[1, j].step(t, a["adc"][:, j], where="post", lw=0.8, label="ADC")
        if math.isfinite(v_ref):
            ax[1, j].axhline(v_ref, color="k", ls="--", lw=0.8, label="V_REF")
        ax[1, j].set_ylabel("[V]")
        ax[1, j].legend(loc="upper right", fontsize=7)
        ax[2, j].plot(t, a["z"][:, j] * 1e6, lw=1)
        ax[2, j].set_ylabel("sensor z [µm]")
        ax[2, j].set_xlabel("time [s]")
    fig.suptitle(title)
    fig.tight_layout()
    paths.append(out_dir / FILES[0])
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(8, 3.5))
    for j, s in enumerate(sides):
        ax.plot(t, a["foot_x"][:, j], label=f"{s} leg")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("foot x [m]")
    ax.set_title(f"leg x positions {title}".strip())
    ax.legend()
    fig.tight_layout()
    paths.append(out_dir / FILES[1])
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)
    return paths
