"""URDF export: loads in yourdfpy, compiles in MuJoCo, same kinematics."""

import mujoco
import numpy as np
import pytest
import yourdfpy

from khr3hv import robot
from khr3hv.scene import ROBOT_XML
from khr3hv.urdf import export_urdf


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    path = export_urdf(tmp_path_factory.mktemp("urdf") / "khr3hv.urdf")
    return path, yourdfpy.URDF.load(str(path), load_meshes=False)


@pytest.fixture(scope="module")
def mjcf():
    return mujoco.MjModel.from_xml_path(str(ROBOT_XML))


def test_urdf_tree_and_limits(exported, mjcf):
    _, urdf = exported
    assert urdf.base_link == robot.TORSO_BODY
    assert list(urdf.actuated_joint_names) == list(robot.JOINT_NAMES)
    for name, (lo, hi) in robot.JOINT_RANGES.items():
        limit = urdf.joint_map[name].limit
        assert (limit.lower, limit.upper) == pytest.approx((lo, hi), abs=1e-6)
        assert limit.effort == pytest.approx(robot.STALL_TORQUE)
        assert limit.velocity == pytest.approx(robot.MAX_SPEED)
    mass = sum(link.inertial.mass for link in urdf.robot.links)
    assert mass == pytest.approx(mujoco.mj_getTotalmass(mjcf))


def _random_configs(n, seed=0):
    rng = np.random.default_rng(seed)
    lo, hi = np.array([robot.JOINT_RANGES[j] for j in robot.JOINT_NAMES]).T
    return rng.uniform(lo, hi, size=(n, len(lo)))


def test_forward_kinematics_agree(exported, mjcf):
    _, urdf = exported
    d = mujoco.MjData(mjcf)
    for q in _random_configs(20):
        d.qpos[:7] = [0, 0, 0, 1, 0, 0, 0]  # torso at the world origin
        d.qpos[7:] = q
        mujoco.mj_kinematics(mjcf, d)
        urdf.update_cfg(dict(zip(robot.JOINT_NAMES, q, strict=True)))
        for b in range(1, mjcf.nbody):
            t = urdf.get_transform(frame_to=mjcf.body(b).name)
            np.testing.assert_allclose(t[:3, 3], d.xpos[b], atol=1e-6)
            np.testing.assert_allclose(t[:3, :3], d.xmat[b].reshape(3, 3), atol=1e-6)


def test_urdf_compiles_in_mujoco(exported, mjcf):
    path, _ = exported
    m = mujoco.MjModel.from_xml_path(str(path))
    # the root link is fixed to the world, and fused into it by MuJoCo
    assert m.njnt == len(robot.JOINT_NAMES)
    names = [m.joint(i).name for i in range(m.njnt)]
    assert names == list(robot.JOINT_NAMES)
    root = mjcf.body(robot.TORSO_BODY).mass[0]
    assert mujoco.mj_getTotalmass(m) == pytest.approx(
        mujoco.mj_getTotalmass(mjcf) - root
    )
    d, dj = mujoco.MjData(m), mujoco.MjData(mjcf)
    for q in _random_configs(5, seed=1):
        d.qpos[:] = q
        dj.qpos[:7] = [0, 0, 0, 1, 0, 0, 0]
        dj.qpos[7:] = q
        mujoco.mj_kinematics(m, d)
        mujoco.mj_kinematics(mjcf, dj)
        for b in range(1, m.nbody):
            np.testing.assert_allclose(
                d.xpos[b], dj.body(m.body(b).name).xpos, atol=1e-6
            )
