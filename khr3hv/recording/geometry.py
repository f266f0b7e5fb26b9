"""The model's geometry as Rerun archetypes, logged once as static data:
each body's visual geoms in its own frame, so that per tick only the body
transforms travel."""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np


def wxyz_to_xyzw(q: np.ndarray) -> np.ndarray:
    """MuJoCo's quaternions (w first) in Rerun's order."""
    return np.asarray(q)[..., [1, 2, 3, 0]]


def _rgba(model: mujoco.MjModel, g: int) -> list[int]:
    m = model.geom_matid[g]
    c = model.mat_rgba[m] if m >= 0 else model.geom_rgba[g]
    return [int(round(255 * float(x))) for x in c]


def _hfield_mesh(model: mujoco.MjModel, h: int):
    nrow, ncol = int(model.hfield_nrow[h]), int(model.hfield_ncol[h])
    rx, ry, top, _ = model.hfield_size[h]
    adr = model.hfield_adr[h]
    z = model.hfield_data[adr : adr + nrow * ncol].reshape(nrow, ncol) * top
    x, y = np.meshgrid(np.linspace(-rx, rx, ncol), np.linspace(-ry, ry, nrow))
    verts = np.stack([x, y, z], -1).reshape(-1, 3)
    r, c = np.meshgrid(np.arange(nrow - 1), np.arange(ncol - 1), indexing="ij")
    a = (r * ncol + c).ravel()
    tris = np.concatenate(
        [
            np.stack([a, a + 1, a + ncol + 1], 1),
            np.stack([a, a + ncol + 1, a + ncol], 1),
        ]
    )
    return verts, tris


def geoms_by_body(model: mujoco.MjModel) -> dict[int, list[tuple[str, Any]]]:
    """Rerun archetypes of each body's visual geoms (collision-only group 3
    left out), in the body's frame: body id -> [(name, archetype)]."""
    import rerun as rr

    out: dict[int, list] = {}
    solid = rr.components.FillMode.Solid
    for b in range(model.nbody):
        ids = [
            g
            for g in np.flatnonzero(model.geom_bodyid == b)
            if model.geom_group[g] != 3 and model.geom_rgba[g][3] > 0
        ]
        items: list[tuple[str, Any]] = []
        by_type: dict[int, list[int]] = {}
        for g in ids:
            by_type.setdefault(int(model.geom_type[g]), []).append(int(g))
        G = mujoco.mjtGeom
        for gt, gs in by_type.items():
            pos, size = model.geom_pos[gs], model.geom_size[gs]
            quat = wxyz_to_xyzw(model.geom_quat[gs])
            col = [_rgba(model, g) for g in gs]
            # boxes and ellipsoids take MuJoCo's half sizes; a sphere's is its radius
            solids = {
                G.mjGEOM_BOX: ("boxes", rr.Boxes3D, size),
                G.mjGEOM_SPHERE: ("spheres", rr.Ellipsoids3D, size[:, :1].repeat(3, 1)),
                G.mjGEOM_ELLIPSOID: ("ellipsoids", rr.Ellipsoids3D, size),
            }
            if gt in solids:
                name, arch, half = solids[gt]
                items.append(
                    (
                        name,
                        arch(
                            centers=pos,
                            half_sizes=half,
                            quaternions=quat,
                            colors=col,
                            fill_mode=solid,
                        ),
                    )
                )
            elif gt == G.mjGEOM_CAPSULE:
                # rerun's capsule runs from its origin along +z: shift by half
                mats = np.empty((len(gs), 9))
                for j, g in enumerate(gs):
                    mujoco.mju_quat2Mat(mats[j], model.geom_quat[g])
                axis = mats.reshape(-1, 3, 3)[:, :, 2]
                start = pos - axis * size[:, 1:2]
                items.append(
                    (
                        "capsules",
                        rr.Capsules3D(
                            lengths=2 * size[:, 1],
                            radii=size[:, 0],
                            translations=start,
                            quaternions=quat,
                            colors=col,
                        ),
                    )
                )
            elif gt == G.mjGEOM_CYLINDER:
                items.append(
                    (
                        "cylinders",
                        rr.Cylinders3D(
                            lengths=2 * size[:, 1],
                            radii=size[:, 0],
                            centers=pos,
                            quaternions=quat,
                            colors=col,
                            fill_mode=solid,
                        ),
                    )
                )
            elif gt == G.mjGEOM_PLANE:
                for j in range(len(gs)):
                    sx, sy = (s if s > 0 else 5.0 for s in size[j, :2])
                    items.append(
                        (
                            f"plane{j}",
                            rr.Boxes3D(
                                centers=[pos[j]],
                                half_sizes=[[sx, sy, 1e-4]],
                                quaternions=[quat[j]],
                                colors=[col[j]],
                                fill_mode=solid,
                            ),
                        )
                    )
            elif gt == G.mjGEOM_HFIELD:
                for j, g in enumerate(gs):
                    v, tri = _hfield_mesh(model, int(model.geom_dataid[g]))
                    R = np.empty(9)
                    mujoco.mju_quat2Mat(R, model.geom_quat[g])
                    v = v @ R.reshape(3, 3).T + pos[j]
                    items.append(
                        (
                            f"hfield{j}",
                            rr.Mesh3D(
                                vertex_positions=v,
                                triangle_indices=tri,
                                albedo_factor=col[j],
                            ),
                        )
                    )
            # mesh geoms: none in this model
        if items:
            out[b] = items
    return out
