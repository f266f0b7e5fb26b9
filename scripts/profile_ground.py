"""Where a rough-ground step's time goes, and what each lever gives.

For each variant of the sole's contact with a height field (sphere-point grid,
contact dimension of the height field) and of the grid's cell size, one
thread runs `episode.run` of the table2 gait (4 seeds, 4 s) on
non-smooth-hard and non-smooth-soft, and times single mj_step calls of a
standing robot split into collision (mj_collision) and the rest. Prints one
Markdown table; smooth-hard is the reference.

    .venv/bin/python scripts/profile_ground.py [--seeds 4] [--duration 4]
"""

from __future__ import annotations

import argparse
import contextlib
import time

import mujoco
import numpy as np

from khr3hv import episode, robot, scene, terrains

VARIANTS = {
    "product": {},
    "points 7x5, condim 6": dict(points=(7, 5), condim=6),
    "points 7x5, condim 3": dict(points=(7, 5), condim=3),
    "points 5x4, condim 6": dict(points=(5, 4), condim=6),
    "points 4x3, condim 3": dict(points=(4, 3), condim=3),
    "cell 7.5 mm": dict(cell=0.0075),
    "cell 2.5 mm": dict(cell=0.0025),
}


@contextlib.contextmanager
def variant(points=None, condim=None):
    """Sole points, and the height fields' contact dimension set in each
    built model: the terrains package has no public setting for it. Capped
    as the ground caps it, by the friction it has (the ground's priority
    makes its condim the contacts')."""
    old = robot.SOLE_POINTS, scene.build_model

    def build_model(*args, **kw):
        m = old[1](*args, **kw)
        hf = m.geom_type == mujoco.mjtGeom.mjGEOM_HFIELD
        fr = m.geom_friction[hf]
        full = np.where(fr[:, 2] > 0, 6, np.where(fr[:, 1] > 0, 4, 3))
        m.geom_condim[hf] = np.minimum(condim, full)
        return m

    robot.SOLE_POINTS = points or old[0]
    if condim is not None:
        scene.build_model = build_model
    try:
        yield
    finally:
        robot.SOLE_POINTS, scene.build_model = old


def step_split(terrain, n=1500) -> tuple[float, float, float]:
    """Mean mj_step and mj_collision time [us] standing, and contacts."""
    m = scene.build_model(terrain=terrain)
    d = mujoco.MjData(m)
    robot.reset(m, d, "stable")
    mujoco.mj_step(m, d, nstep=300)
    t0 = time.perf_counter()
    for _ in range(n):
        mujoco.mj_step(m, d)
    step = (time.perf_counter() - t0) / n * 1e6
    t0 = time.perf_counter()
    for _ in range(n):
        mujoco.mj_collision(m, d)
    coll = (time.perf_counter() - t0) / n * 1e6
    return step, coll, d.ncon


def closed_loop(terrain, seeds, duration) -> tuple[float, dict]:
    """Closed-loop physics steps per second on one thread, and metrics."""
    cfg = episode.EpisodeConfig(terrain=terrain, duration=duration)
    t0 = time.perf_counter()
    r = episode.run(cfg, seeds=range(seeds), nthread=1)
    wall = time.perf_counter() - t0
    return seeds * duration / 1e-3 / wall, r.metrics


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--duration", type=float, default=4.0, help="[s]")
    a = ap.parse_args()
    print(
        f"one thread; closed loop: table2, seeds 0..{a.seeds - 1}, "
        f"{a.duration:g} s; standing: mj_step split"
    )
    print(
        "| ground | variant | closed loop steps/s | vs smooth-hard "
        "| standing step us | of it collision us | contacts | falls | steps (mean) |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    ref, _ = closed_loop(terrains.get("smooth-hard"), a.seeds, a.duration)
    s, c, n = step_split(terrains.get("smooth-hard"))
    print(f"| smooth-hard | product | {ref:.0f} | 1.00 | {s:.0f} | {c:.0f} | {n} | | |")
    for name in ("non-smooth-hard", "non-smooth-soft"):
        for label, v in VARIANTS.items():
            t = terrains.get(name)
            if "cell" in v:
                t = terrains.replace(t, cell_size=v["cell"])
            with variant(v.get("points"), v.get("condim")):
                rate, m = closed_loop(t, a.seeds, a.duration)
                s, c, n = step_split(t)
            print(
                f"| {name} | {label} | {rate:.0f} | {rate / ref:.2f} | {s:.0f} "
                f"| {c:.0f} | {n} | {int(m['fell'].sum())}/{a.seeds} "
                f"| {np.mean(m['steps']):.1f} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
