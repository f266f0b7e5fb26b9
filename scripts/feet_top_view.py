"""Top view of both feet in the stable pose: sole outlines, the single- and
double-support polygons and the centre-of-mass projection, also in the
lean_left pose (weight shifted onto the left foot). Each pose is its keyframe
held 1 s on the flat floor of scene.xml. Writes docs/feet_top_view.png and
prints the numbers.

    .venv/bin/python scripts/feet_top_view.py
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import mujoco
import numpy as np

import khr3hv  # noqa: F401  (registers the sensor plugin)
from khr3hv import robot
from khr3hv.scene import SCENE_XML

OUT = Path(__file__).resolve().parents[1] / "docs" / "feet_top_view.png"


def corners(data: mujoco.MjData, model: mujoco.MjModel, geom: str) -> np.ndarray:
    """The pad box's four bottom corners (x, y) [m], counter-clockwise."""
    g = model.geom(geom)
    hx, hy, hz = g.size
    rot = data.geom_xmat[g.id].reshape(3, 3)
    local = np.array([[-hx, -hy, -hz], [hx, -hy, -hz], [hx, hy, -hz], [-hx, hy, -hz]])
    return (data.geom_xpos[g.id] + local @ rot.T)[:, :2]


def hull(points: np.ndarray) -> np.ndarray:
    """Convex hull (monotone chain), counter-clockwise."""
    pts = sorted(map(tuple, points))

    def half(seq):
        out: list[tuple] = []
        for p in seq:
            while len(out) >= 2:
                (ax, ay), (bx, by) = out[-2], out[-1]
                if (bx - ax) * (p[1] - ay) - (by - ay) * (p[0] - ax) > 0:
                    break
                out.pop()
            out.append(p)
        return out[:-1]

    return np.array(half(pts) + half(pts[::-1]))


def margin(poly: np.ndarray, p: np.ndarray) -> float:
    """Distance [m] from p to the nearest edge of a convex polygon (ccw);
    negative outside."""
    d = []
    for a, b in zip(poly, np.roll(poly, -1, axis=0), strict=True):
        e = b - a
        n = np.array([e[1], -e[0]]) / np.hypot(*e)  # outward normal
        d.append(-(p - a) @ n)
    return float(min(d))


def pose(model: mujoco.MjModel, key: str) -> tuple[mujoco.MjData, np.ndarray]:
    data = mujoco.MjData(model)
    robot.reset(model, data, key)
    mujoco.mj_step(model, data, nstep=1000)
    return data, data.subtree_com[model.body(robot.TORSO_BODY).id][:2].copy()


def main() -> None:
    model = mujoco.MjModel.from_xml_path(str(SCENE_XML))
    mm = 1e3
    fig, axes = plt.subplots(1, 2, figsize=(8.0, 6.2), sharey=True)
    for ax, key in zip(axes, ("stable", "lean_left"), strict=True):
        data, com = pose(model, key)
        feet = {s: corners(data, model, f"{s}_foot_pad") for s in robot.SIDES}
        loads = [data.sensor(n).data[0] for n in robot.sensor_names()]
        if key == "stable":
            poly, what = hull(np.vstack(list(feet.values()))), "double-support polygon"
            gap = feet["left"][:, 1].min() - feet["right"][:, 1].max()
            print(f"inner gap between the soles: {gap * mm:.1f} mm")
        else:
            poly, what = feet["left"], "left sole (single support)"
        inside = margin(poly, com)
        share = loads[0] / sum(loads)
        print(
            f"{key}: CoM at ({com[0] * mm:.1f}, {com[1] * mm:.1f}) mm, "
            f"{inside * mm:.1f} mm inside the {what}; left foot carries "
            f"{share:.0%} of {sum(loads):.2f} N"
        )
        ax.fill(*(poly * mm).T, color="0.85", label=what)
        for s, c in zip(robot.SIDES, ("tab:blue", "tab:orange"), strict=True):
            ring = np.vstack([feet[s], feet[s][:1]]) * mm
            ax.plot(*ring.T, color=c, lw=2, label=f"{s} sole")
        ax.plot(*(com * mm), "k+", ms=14, mew=2, label="centre of mass")
        ax.set_title(
            f"{key}: CoM {inside * mm:.0f} mm inside; left foot {share:.0%} of load",
            fontsize=10,
        )
        ax.set_xlabel("x (forward) [mm]")
        ax.set_aspect("equal")
        ax.grid(alpha=0.3)
        ax.set_ylim(-115, 150)
    axes[0].set_ylabel("y (left) [mm]")
    axes[0].legend(loc="upper center", fontsize=7, ncol=2, framealpha=0.9)
    axes[1].legend(loc="upper center", fontsize=7, ncol=2, framealpha=0.9)
    fig.suptitle("KHR-3HV feet, top view (keyframe held 1 s on a flat floor)")
    fig.tight_layout()
    fig.savefig(OUT, dpi=110)
    print(f"wrote {OUT.relative_to(OUT.parents[1])}")


if __name__ == "__main__":
    main()
