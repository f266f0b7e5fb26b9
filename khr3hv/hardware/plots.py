"""The analyzer's figure: the paper's Fig. 6f."""

from __future__ import annotations

import math
import os
from pathlib import Path

from khr3hv.hardware.analysis import SIDES, Analysis
from khr3hv.hardware.logs import Log


def plot(items: list[tuple[Log, Analysis]], path: str | os.PathLike) -> Path:
    """The paper's Fig. 6f: V_L, V_R against time with V_REF, touchdowns and
    transit delays shaded; one panel per log (real above simulated)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(
        len(items), 1, figsize=(9, 2.8 * len(items)), sharex=True, squeeze=False
    )
    colors = ("tab:blue", "tab:red")
    for ax, (log, an) in zip(axes[:, 0], items, strict=True):
        for j, side in enumerate(SIDES):
            ax.plot(
                log.t, log.v[:, j], color=colors[j], lw=1, label=f"V_{side[0].upper()}"
            )
            f = an.feet[j]
            for td, d in zip(f.steps, f.delays, strict=True):
                ax.axvline(td, color=colors[j], lw=0.5, ls=":")
                if not math.isnan(d):
                    ax.axvspan(td, td + d, color=colors[j], alpha=0.15, lw=0)
        ax.axhline(an.v_ref, color="k", ls="--", lw=0.8, label="V_REF")
        s = an.summary()
        ax.set_title(
            f"{log.label}: {s['steps']} steps, mean step {s['mean_step_s']:.3f} s, "
            f"mean transit delay {s['mean_transit_delay_s'] * 1e3:.0f} ms",
            fontsize=9,
        )
        ax.set_ylabel("V_out [V]")
        ax.legend(loc="upper right", fontsize=8)
    axes[-1, 0].set_xlabel("time [s]  (dotted: touchdown, shaded: transit delay)")
    fig.tight_layout()
    from khr3hv.plots import save_new

    return save_new(fig, path)
