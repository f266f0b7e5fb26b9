"""Matplotlib figures of one run, from the per-tick arrays of
ticks.Recorder (or the same arrays read back by `khr3hv inspect`)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

FILES = ("feet.png", "legs_x.png")
SIDES = ("left", "right")
# the per-tick arrays (ticks.Recorder.arrays) the figures draw
PLOTTED = ("time", "f_press", "V_out", "adc", "z", "foot_x")
# figure margins (fractions of the figure): tight_layout's choice for these
# labels, with room for a tick label two digits wider
FEET_MARGINS = dict(
    left=0.07, right=0.985, bottom=0.085, top=0.9, wspace=0.16, hspace=0.12
)
LEGS_MARGINS = dict(left=0.1, right=0.98, bottom=0.17, top=0.895)
# tick artists made ahead on a laid-out figure: as many as these axes draw
# (8 in the default run); a figure that needs more makes them as it draws
TICKS = 10


def save_new(fig, path: str | Path, dpi: int = 110) -> Path:
    """Save and close fig at path, a file that must not exist yet (never
    overwrites a user's figure: FileExistsError)."""
    import matplotlib.pyplot as plt

    path = Path(path)
    with open(path, "xb") as f:
        fig.savefig(f, dpi=dpi, format=path.suffix.lstrip(".") or "png")
    plt.close(fig)
    return path


def backend():
    """pyplot on the Agg backend (files only, no display)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def prepare(only: tuple[str, ...] = FILES) -> dict[str, tuple]:
    """The figures of FILES named in `only` laid out with no data: their
    axes, labels and tick artists (what the drawing otherwise makes first),
    for plot_run(prepared=...). The drawn files are the same."""
    return {name: _FIGURES[name][0]() for name in only}


def plot_run(
    a: dict[str, np.ndarray],
    out_dir: str | Path,
    *,
    v_ref: float,
    title: str = "",
    only: tuple[str, ...] = FILES,
    prepared: dict[str, tuple] | None = None,
) -> list[Path]:
    """Writes feet.png (per foot f_press, V_out, ADC reading with V_REF,
    sensor z) and legs_x.png (left/right foot x, the paper's Fig. 5), or
    those of FILES named in `only`; on prepare()'s figures where given
    (each taken out of `prepared` as it is drawn; the others are left)."""
    out_dir = Path(out_dir)
    prepared = prepared or {}
    paths = []
    for name, (layout, draw) in _FIGURES.items():
        if name in only:
            fig_ax = prepared.pop(name, None) or layout()
            paths.append(draw(*fig_ax, a, out_dir / name, v_ref=v_ref, title=title))
    return paths


def _ticks_ahead(axes) -> None:
    for ax in axes:
        ax.xaxis.get_major_ticks(TICKS)
        ax.yaxis.get_major_ticks(TICKS)


def _feet_layout() -> tuple:
    plt = backend()
    # fixed margins (as tight_layout chose them for these labels): measuring
    # every text for the layout took a third of the drawing
    fig, ax = plt.subplots(3, 2, figsize=(11, 7), sharex=True)
    fig.subplots_adjust(**FEET_MARGINS)
    for j, s in enumerate(SIDES):
        ax[0, j].set_ylabel("f_press [N]")
        ax[0, j].set_title(f"{s} foot")
        ax[1, j].set_ylabel("[V]")
        ax[2, j].set_ylabel("sensor z [µm]")
        ax[2, j].set_xlabel("time [s]")
    _ticks_ahead(ax.flat)
    return fig, ax


def _feet(fig, ax, a: dict[str, np.ndarray], path: Path, *, v_ref: float, title: str):
    t = a["time"]
    for j in range(len(SIDES)):
        ax[0, j].plot(t, a["f_press"][:, j], lw=1)
        ax[1, j].plot(t, a["V_out"][:, j], lw=1, label="V_out")
        ax[1, j].step(t, a["adc"][:, j], where="post", lw=0.8, label="ADC")
        if math.isfinite(v_ref):
            ax[1, j].axhline(v_ref, color="k", ls="--", lw=0.8, label="V_REF")
        ax[1, j].legend(loc="upper right", fontsize=7)
        ax[2, j].plot(t, a["z"][:, j] * 1e6, lw=1)
    fig.suptitle(title)
    return _save(fig, path)


def _legs_layout() -> tuple:
    plt = backend()
    fig, ax = plt.subplots(figsize=(8, 3.5))
    fig.subplots_adjust(**LEGS_MARGINS)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("foot x [m]")
    _ticks_ahead([ax])
    return fig, ax


def _legs(fig, ax, a: dict[str, np.ndarray], path: Path, *, v_ref: float, title: str):
    del v_ref  # _feet's signature: no reference line here
    t = a["time"]
    for j, s in enumerate(SIDES):
        ax.plot(t, a["foot_x"][:, j], label=f"{s} leg")
    ax.set_title(f"leg x positions {title}".strip())
    ax.legend()
    return _save(fig, path)


def _save(fig, path: Path) -> Path:
    import matplotlib.pyplot as plt

    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


# each file's layout (prepare) and drawing (plot_run), in FILES' order
_FIGURES = {FILES[0]: (_feet_layout, _feet), FILES[1]: (_legs_layout, _legs)}
