"""URDF export of the KHR-3HV (kinematic tree, inertials, limits, simple
shapes) with yourdfpy, for ROS users.

The floating base is left out: the torso is the root link. URDF has no
capsule, so capsules are written as cylinders of the same length and radius.
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import yourdfpy

from khr3hv import robot
from khr3hv.scene import ROBOT_XML


def _origin(pos, quat) -> np.ndarray:
    t = np.eye(4)
    mat = np.empty(9)
    mujoco.mju_quat2Mat(mat, np.asarray(quat, float))
    t[:3, :3] = mat.reshape(3, 3)
    t[:3, 3] = pos
    return t


def _geometry(model: mujoco.MjModel, g: int) -> yourdfpy.Geometry | None:
    size = model.geom_size[g]
    kind = int(model.geom_type[g])
    if kind == mujoco.mjtGeom.mjGEOM_BOX:
        return yourdfpy.Geometry(box=yourdfpy.Box(size=2 * size))
    if kind == mujoco.mjtGeom.mjGEOM_SPHERE:
        return yourdfpy.Geometry(sphere=yourdfpy.Sphere(radius=float(size[0])))
    if kind in (
        int(mujoco.mjtGeom.mjGEOM_CAPSULE),
        int(mujoco.mjtGeom.mjGEOM_CYLINDER),
    ):
        cyl = yourdfpy.Cylinder(radius=float(size[0]), length=float(2 * size[1]))
        return yourdfpy.Geometry(cylinder=cyl)
    return None


def _material(model: mujoco.MjModel, g: int) -> yourdfpy.Material:
    mat = model.geom_matid[g]
    if mat >= 0:
        return yourdfpy.Material(
            name=model.material(mat).name,
            color=yourdfpy.Color(rgba=np.array(model.mat_rgba[mat])),
        )
    return yourdfpy.Material(name="default", color=yourdfpy.Color(rgba=np.ones(4)))


def robot_urdf(model: mujoco.MjModel | None = None) -> yourdfpy.URDF:
    """The robot as a yourdfpy.URDF, built from the compiled MJCF."""
    if model is None:
        model = mujoco.MjModel.from_xml_path(str(ROBOT_XML))
    links, joints = [], []
    for b in range(1, model.nbody):
        body = model.body(b)
        inertial = yourdfpy.Inertial(
            origin=_origin(model.body_ipos[b], model.body_iquat[b]),
            mass=float(model.body_mass[b]),
            inertia=np.diag(model.body_inertia[b]),
        )
        link = yourdfpy.Link(name=body.name, inertial=inertial)
        for g in np.flatnonzero(model.geom_bodyid == b):
            geometry = _geometry(model, g)
            if geometry is None:
                continue
            name = model.geom(g).name or None
            origin = _origin(model.geom_pos[g], model.geom_quat[g])
            if model.geom_contype[g] or model.geom_conaffinity[g]:
                link.collisions.append(
                    yourdfpy.Collision(name=name, origin=origin, geometry=geometry)
                )
            else:
                link.visuals.append(
                    yourdfpy.Visual(
                        name=name,
                        origin=origin,
                        geometry=geometry,
                        material=_material(model, g),
                    )
                )
        links.append(link)
        if b == 1:
            continue  # the root: its free joint is the floating base
        j = model.body_jntadr[b]
        if model.body_jntnum[b] == 0:
            joints.append(
                yourdfpy.Joint(
                    name=f"{body.name}_fixed",
                    type="fixed",
                    parent=model.body(model.body_parentid[b]).name,
                    child=body.name,
                    origin=_origin(model.body_pos[b], model.body_quat[b]),
                )
            )
            continue
        if (
            model.body_jntnum[b] != 1
            or model.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE
        ):
            raise ValueError(f"body {body.name!r} needs one hinge joint or none")
        act = mujoco.mj_name2id(
            model, mujoco.mjtObj.mjOBJ_ACTUATOR, model.joint(j).name
        )
        effort = (
            float(model.actuator_forcerange[act][1]) if act >= 0 else robot.STALL_TORQUE
        )
        lo, hi = model.jnt_range[j]
        joints.append(
            yourdfpy.Joint(
                name=model.joint(j).name,
                type="revolute",
                parent=model.body(model.body_parentid[b]).name,
                child=body.name,
                origin=_origin(model.body_pos[b], model.body_quat[b]),
                axis=np.array(model.jnt_axis[j]),
                limit=yourdfpy.Limit(
                    effort=effort,
                    velocity=robot.MAX_SPEED,
                    lower=float(lo),
                    upper=float(hi),
                ),
                dynamics=yourdfpy.Dynamics(
                    damping=float(model.dof_damping[model.jnt_dofadr[j]]),
                    friction=float(model.dof_frictionloss[model.jnt_dofadr[j]]),
                ),
            )
        )
    return yourdfpy.URDF(
        robot=yourdfpy.Robot(name="khr3hv", links=links, joints=joints),
        load_meshes=False,
    )


def export_urdf(path: str | Path, model: mujoco.MjModel | None = None) -> Path:
    """Write the robot's URDF to `path`; return the path."""
    path = Path(path)
    robot_urdf(model).write_xml_file(str(path))
    return path
