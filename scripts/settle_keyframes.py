"""Settle the KHR-3HV keyframes on the flat floor of scene.xml.

Each pose of khr3hv.robot.POSES is held by its servos (ctrl) from a start
with the pads' bottoms at z = 0 for 3 s; the settled qpos becomes the
keyframe. Prints the <keyframe> entries; --write puts them into khr3hv.xml
(comments kept) and prints the standing heights for khr3hv/robot.py.

    .venv/bin/python scripts/settle_keyframes.py --write
"""

from __future__ import annotations

import argparse
import re

import mujoco
import numpy as np

import khr3hv  # noqa: F401  (registers the sensor plugin)
from khr3hv import robot
from khr3hv.scene import ROBOT_XML, SCENE_XML

SETTLE_S = 3.0


def settle(model: mujoco.MjModel, pose: dict[str, float]) -> np.ndarray:
    data = mujoco.MjData(model)
    ctrl = robot.ctrl_vector(pose, model)
    for name, q in pose.items():
        data.joint(name).qpos = q
    data.ctrl[:] = ctrl
    data.qpos[2] = 0.3
    mujoco.mj_kinematics(model, data)
    pads = [model.geom(f"{s}_foot_pad") for s in robot.SIDES]
    bottom = min(
        data.geom_xpos[g.id][2] - g.size[2] for g in pads
    )  # pads are flat in every pose's start
    data.qpos[2] -= bottom
    for _ in range(round(SETTLE_S / model.opt.timestep)):
        mujoco.mj_step(model, data)
    return data.qpos.copy()


def fmt(a: np.ndarray) -> str:
    out = (f"{v + 0.0:.5f}".rstrip("0").rstrip(".") for v in a)
    return " ".join("0" if s in ("", "-0") else s for s in out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--write", action="store_true", help="update khr3hv.xml")
    args = ap.parse_args()
    model = mujoco.MjModel.from_xml_path(str(SCENE_XML))
    text = ROBOT_XML.read_text()
    for name in robot.KEYFRAMES:
        qpos = np.round(settle(model, robot.POSES[name]), 5)
        ctrl = robot.ctrl_vector(robot.POSES[name], model)
        rows = (fmt(qpos[:7]), fmt(qpos[7:14]), fmt(qpos[14:]))
        q = 'qpos="' + "\n            ".join(rows) + '"'
        c = f'ctrl="{fmt(np.round(ctrl, 6))}"'
        print(f"{name}: torso z {qpos[2]:.5f} m")
        pat = re.compile(rf'(<key name="{name}"\s+)qpos="[^"]*"\s+ctrl="[^"]*"')
        text, n = pat.subn(lambda m, q=q, c=c: f"{m.group(1)}{q}\n      {c}", text)
        if n != 1:
            raise SystemExit(f"keyframe {name!r} not found once in {ROBOT_XML.name}")
    if args.write:
        ROBOT_XML.write_text(text)
        print(f"wrote {ROBOT_XML.name}")


if __name__ == "__main__":
    main()
