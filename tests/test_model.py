"""The KHR-3HV MJCF: mass, names, ranges, keyframes and the servo model."""

import mujoco
import numpy as np
import pytest

from khr3hv import robot
from khr3hv.scene import ROBOT_XML, SCENE_XML


@pytest.fixture(scope="module")
def model():
    return mujoco.MjModel.from_xml_path(str(ROBOT_XML))


def fixed_base(gravity=True) -> mujoco.MjModel:
    """The robot hung in the air by its torso, without a floor."""
    spec = mujoco.MjSpec.from_file(str(ROBOT_XML))
    spec.delete(spec.joint(robot.ROOT_JOINT))
    for key in list(spec.keys):
        spec.delete(key)
    if not gravity:
        spec.option.gravity = [0, 0, 0]
    return spec.compile()


def test_total_mass(model):
    mass = mujoco.mj_getTotalmass(model)
    assert 1.37 <= mass <= 1.46
    assert mass == pytest.approx(robot.MASS)


def test_options(model):
    assert model.opt.timestep == 0.001
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST


def test_joint_and_actuator_names(model):
    joints = [model.joint(i).name for i in range(model.njnt)]
    assert joints == [robot.ROOT_JOINT, *robot.JOINT_NAMES]
    assert len(robot.JOINT_NAMES) == 17
    assert model.nu == 17
    acts = [model.actuator(i).name for i in range(model.nu)]
    assert acts == list(robot.ACTUATOR_NAMES)
    for i, name in enumerate(acts):
        assert model.joint(model.actuator_trnid[i, 0]).name == name


def test_joint_ranges_match_constants(model):
    for name, (lo, hi) in robot.JOINT_RANGES.items():
        np.testing.assert_allclose(model.joint(name).range, (lo, hi), atol=1e-6)
        np.testing.assert_allclose(model.actuator(name).ctrlrange, (lo, hi), atol=1e-6)


def test_servo_parameters(model):
    for name in robot.JOINT_NAMES:
        dof = model.joint(name).dofadr[0]
        a = model.actuator(name)
        np.testing.assert_allclose(
            a.forcerange, (-robot.STALL_TORQUE, robot.STALL_TORQUE)
        )
        assert a.gainprm[0] == robot.KP
        assert a.biasprm[1:3].tolist() == [-robot.KP, -robot.KV]
        assert model.dof_damping[dof] == pytest.approx(robot.BACK_EMF_DAMPING)
        assert model.dof_armature[dof] == robot.ARMATURE
        assert model.dof_frictionloss[dof] == robot.FRICTIONLOSS
    assert robot.MAX_SPEED == pytest.approx(7.48, abs=1e-3)
    # no-load speed of the torque-speed line is the rated speed
    assert robot.STALL_TORQUE / robot.BACK_EMF_DAMPING == pytest.approx(
        robot.MAX_SPEED, rel=1e-4
    )


def test_ics_conversion():
    assert robot.rad_to_ics(0.0) == 7500
    assert robot.rad_to_ics(np.radians(135)) == 11500
    assert robot.rad_to_ics(np.radians(-135)) == 3500
    assert robot.rad_to_ics(10.0) == 11500  # clipped
    assert robot.rad_to_ics(0.1, sign=-1) == 7500 - round(0.1 * robot.ICS_PER_RAD)
    q = np.linspace(-2.3, 2.3, 11)
    np.testing.assert_allclose(
        robot.ics_to_rad(robot.rad_to_ics(q)), q, atol=0.5 / robot.ICS_PER_RAD
    )
    assert robot.ics_to_rad(11500) == pytest.approx(np.radians(135))
    with pytest.raises(ValueError):
        robot.ics_to_rad(3000)


def test_keyframes(model):
    keys = [model.key(i).name for i in range(model.nkey)]
    assert keys == list(robot.KEYFRAMES)
    for name, pose in robot.POSES.items():
        np.testing.assert_allclose(
            model.key(name).ctrl, robot.ctrl_vector(pose, model), atol=1e-9
        )
    assert model.key("stable").qpos[2] == robot.STANDING_HEIGHT
    assert model.key("zero").qpos[2] == robot.ZERO_POSE_HEIGHT
    stable = model.key("stable").ctrl
    knees = [model.actuator(f"{s}_knee").id for s in robot.SIDES]
    assert np.all((stable[knees] > 0.2) & (stable[knees] < 0.8))  # slightly bent


def test_standing_height_and_robot_height():
    m = mujoco.MjModel.from_xml_path(str(SCENE_XML))
    d = mujoco.MjData(m)
    robot.reset(m, d, "zero")
    head = m.geom("head_collision")
    top = d.geom_xpos[head.id][2] + head.size[0]
    assert top == pytest.approx(robot.ROBOT_HEIGHT, abs=0.005)
    assert 0.38 < top < 0.42  # about 0.40 m (docs/references.md)
    for key, height in (
        ("zero", robot.ZERO_POSE_HEIGHT),
        ("stable", robot.STANDING_HEIGHT),
    ):
        robot.reset(m, d, key)
        # the keyframe height puts the pads on the floor (no more than 0.5 mm sunk)
        pads = [d.geom(f"{s}_foot_pad") for s in robot.SIDES]
        bottoms = [g.xpos[2] - robot.PAD_THICKNESS / 2 for g in pads]
        np.testing.assert_allclose(bottoms, 0.0, atol=5e-4)
        assert d.qpos[2] == height


def _roll_partner(joint: str) -> str | None:
    # a leg rolled inward alone would hit the other leg, as on the robot: the
    # other leg's roll joint moves alongside
    if "hip_roll" in joint or "ankle_roll" in joint:
        side, other = (
            ("left", "right") if joint.startswith("left") else ("right", "left")
        )
        return joint.replace(side, other)
    return None


def test_joint_ranges_reached_without_self_collision():
    m = fixed_base()
    d = mujoco.MjData(m)
    worst = 0.0
    for name in robot.JOINT_NAMES:
        for limit in m.joint(name).range:
            mujoco.mj_resetData(m, d)
            d.actuator(name).ctrl = limit
            partner = _roll_partner(name)
            if partner:
                d.actuator(partner).ctrl = np.clip(limit, *m.joint(partner).range)
            for _ in range(800):
                mujoco.mj_step(m, d)
                assert d.ncon == 0, (
                    f"{name} -> {limit:.3f}: self contact "
                    f"{m.geom(d.contact[0].geom1).name}/{m.geom(d.contact[0].geom2).name}"
                )
            err = abs(d.joint(name).qpos[0] - limit)
            worst = max(worst, err)
            # gravity against a 20 N m/rad servo: at most ~0.02 rad
            assert err < 0.03, f"{name} stopped {err:.3f} rad short of {limit:.3f}"
    assert worst > 0  # the check ran


def test_speed_limit_step_command():
    """A saturated servo with no external load tops out at the rated speed."""
    m = fixed_base(gravity=False)
    d = mujoco.MjData(m)
    top = {}
    for name in robot.JOINT_NAMES:
        lo, hi = m.joint(name).range
        mujoco.mj_resetData(m, d)
        d.joint(name).qpos = lo
        d.actuator(name).ctrl = hi  # step to the far end
        vmax = 0.0
        for _ in range(int(0.6 / m.opt.timestep)):
            mujoco.mj_step(m, d)
            vmax = max(vmax, np.abs(d.qvel).max())
        top[name] = vmax
    limit = robot.MAX_SPEED * (1 + robot.SPEED_MARGIN)
    assert max(top.values()) <= limit, top
    # the limit is what stops the joints: every long-range joint gets close to it
    long_range = [n for n in robot.JOINT_NAMES if np.ptp(m.joint(n).range) > 1.5]
    assert min(top[n] for n in long_range) > 0.95 * robot.MAX_SPEED, top


def test_sole_geometry_matches_public_sources():
    """Sole outline, thickness, offset from the ankle roll axis and the gap
    between the feet against the two public sources (model README table):
    Webots' PROTO (halved) 108 x 71 x 16.5 mm, 62 mm outboard and 9 mm
    inboard of the roll axis, gap 8-16 mm; CAD renders 77 mm wide, 66/11 mm,
    gap 11 mm, 16 mm thick."""
    m = mujoco.MjModel.from_xml_path(str(SCENE_XML))
    d = mujoco.MjData(m)
    robot.reset(m, d, "stable")
    gap = []
    for side, sign in (("left", 1), ("right", -1)):
        sole, pad = m.geom(f"{side}_sole"), m.geom(f"{side}_foot_pad")
        np.testing.assert_allclose(2 * pad.size[:2], robot.FOOT_SIZE, atol=1e-9)
        length, width = 2 * sole.size[:2]
        assert 0.105 <= length <= 0.110 and 0.071 <= width <= 0.077
        thick = 2 * sole.size[2] + 2 * pad.size[2]
        assert 0.016 <= thick <= 0.0165
        assert thick == pytest.approx(robot.SOLE_THICKNESS)
        # in the ankle roll frame: the sole's reach either side of the axis
        roll = m.body(robot.FOOT_BODIES[side]).id
        rot = d.xmat[roll].reshape(3, 3)
        local = rot.T @ (d.geom_xpos[pad.id] - d.xpos[roll])
        outboard = sign * local[1] + width / 2
        inboard = width / 2 - sign * local[1]
        assert 0.062 - 1e-6 <= outboard <= 0.066 and 0.009 - 1e-6 <= inboard <= 0.011
        assert abs(local[0]) < 1e-3  # centred fore-aft under the roll axis
        assert -local[2] + pad.size[2] == pytest.approx(robot.SOLE_BELOW_ROLL, abs=1e-6)
        # roll-to-pitch fore-aft offsets under 1 mm; pitch chain and roll axes
        thigh = d.xpos[m.body(f"{side}_thigh").id] - d.xpos[m.body(robot.TORSO_BODY).id]
        assert sign * thigh[1] == pytest.approx(robot.LEG_PITCH_Y, abs=2e-4)
        for child in (f"{side}_thigh", robot.FOOT_BODIES[side]):
            assert abs(m.body(child).pos[0]) < 1e-3
        chain = ("hip", "thigh", "shank", "ankle", "foot")
        roll_y = sum(m.body(f"{side}_{b}").pos[1] for b in chain)
        assert sign * roll_y == pytest.approx(robot.ANKLE_ROLL_Y, abs=2e-4)
        gap.append(sign * d.geom_xpos[pad.id][1] - width / 2)
    inner_gap = sum(gap)
    assert 0.008 <= inner_gap <= 0.016, inner_gap


def test_foot_mass_and_inertia_match_the_sole():
    """0.042 kg foot (17-DOF source) with the inertia of its bracket and a
    plate the sole's size: its centre of mass lies over the sole, outboard."""
    m = mujoco.MjModel.from_xml_path(str(ROBOT_XML))
    for side, sign in (("left", 1), ("right", -1)):
        foot = m.body(robot.FOOT_BODIES[side])
        assert foot.mass[0] == pytest.approx(0.042)
        assert 0 < sign * foot.ipos[1] < robot.SOLE_OUTBOARD
        # a 30 g plate of 108 x 71 mm alone gives Izz = 4.2e-5 kg m^2
        ixx, iyy, izz = foot.inertia
        assert izz > iyy > ixx > 0 and izz >= 0.03 / 12 * (0.108**2 + 0.071**2)
        assert m.body(robot.SOLE_BODIES[side]).mass[0] == 0  # rigid: part of the foot


@pytest.mark.parametrize("path", [ROBOT_XML, SCENE_XML], ids=lambda p: p.name)
def test_model_file_holds_every_keyframe(path):
    """In the spirit of MuJoCo Menagerie's model checks: the file compiles,
    every moving body has a positive mass and a physical inertia (triangle
    inequality), and from each keyframe 1 s of simulation holding its ctrl
    stays finite and warning-free; on the scene's floor the standing
    keyframes stay up. (A sole is welded to its foot and massless: the
    foot's inertial holds the sole plate.)"""
    m = mujoco.MjModel.from_xml_path(str(path))
    for b in range(1, m.nbody):
        i = m.body_inertia[b]
        if m.body_dofnum[b] == 0:
            continue
        assert m.body_mass[b] > 0, m.body(b).name
        assert all(i[k] <= i[(k + 1) % 3] + i[(k + 2) % 3] + 1e-12 for k in range(3))
    d = mujoco.MjData(m)
    torso = m.body(robot.TORSO_BODY).id
    for k in range(m.nkey):
        mujoco.mj_resetDataKeyframe(m, d, k)
        for _ in range(round(1.0 / m.opt.timestep)):
            mujoco.mj_step(m, d)
        assert np.isfinite(d.qpos).all() and np.isfinite(d.qacc).all()
        assert not any(d.warning[w].number for w in range(len(d.warning)))
        if path == SCENE_XML and m.key(k).name in ("stable", "lean_left", "zero"):
            assert d.xpos[torso, 2] > 0.9 * m.key(k).qpos[2], m.key(k).name


def test_robot_xml_opens_in_plain_mujoco():
    """khr3hv.xml needs no plugin (a fresh interpreter that never imports
    khr3hv opens it); the FlexiForce sensors come with scene.xml."""
    import subprocess
    import sys

    code = (
        "import mujoco, sys; m = mujoco.MjModel.from_xml_path(sys.argv[1]); "
        "print(m.nu, m.nplugin)"
    )
    out = subprocess.run(
        [sys.executable, "-c", code, str(ROBOT_XML)],
        capture_output=True,
        text=True,
        check=True,
    ).stdout.split()
    assert out == [str(robot.NJOINT), "0"]
    scene = mujoco.MjModel.from_xml_path(str(SCENE_XML))
    names = {scene.sensor(i).name for i in range(scene.nsensor)}
    assert set(robot.sensor_names("single")) <= names and scene.nplugin == 2
