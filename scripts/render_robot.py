"""Render the KHR-3HV in its stable stance to docs/robot.png, offscreen.

Needs an OpenGL backend without a display: MUJOCO_GL=egl (a GPU or Mesa's
EGL), else MUJOCO_GL=osmesa (apt: libosmesa6). This script tries egl, then
osmesa, unless MUJOCO_GL is already set.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _renderer(model, height, width):
    import mujoco

    return mujoco.Renderer(model, height=height, width=width)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "robot.png")
    parser.add_argument("--keyframe", default="stable")
    parser.add_argument("--width", type=int, default=960)
    parser.add_argument("--height", type=int, default=960)
    args = parser.parse_args(argv)

    backends = [os.environ["MUJOCO_GL"]] if "MUJOCO_GL" in os.environ else []
    backends = backends or ["egl", "osmesa"]
    # the backend is fixed when mujoco is imported: try each in a fresh process
    if len(backends) > 1:
        import subprocess

        for gl in backends:
            env = dict(os.environ, MUJOCO_GL=gl, PYOPENGL_PLATFORM=gl)
            cmd = [sys.executable, __file__, *(argv or sys.argv[1:])]
            if subprocess.run(cmd, env=env).returncode == 0:
                return 0
        print("no offscreen OpenGL backend worked (tried egl, osmesa)")
        return 1

    import matplotlib.image
    import mujoco

    import khr3hv  # noqa: F401  (registers the sensor plugin)
    from khr3hv import robot, scene

    model = scene.build_model()
    data = mujoco.MjData(model)
    robot.reset(model, data, args.keyframe)
    mujoco.mj_step(model, data, nstep=200)

    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.lookat[:] = [0, 0, 0.19]
    cam.distance = 0.75
    cam.azimuth = 145
    cam.elevation = -12
    with _renderer(model, args.height, args.width) as renderer:
        renderer.update_scene(data, camera=cam)
        pixels = renderer.render()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    matplotlib.image.imsave(args.out, pixels)
    print(f"wrote {args.out.name} ({os.environ.get('MUJOCO_GL')})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
