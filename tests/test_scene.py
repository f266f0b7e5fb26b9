"""The scene builder and the standing test on scene.xml's flat floor."""

import mujoco
import numpy as np
import pytest

from khr3hv import robot, scene, terrains
from khr3hv.sensor import NOUT, SensorParams, steady_state


class TileTerrain:
    """Test double for the terrain interface: one box as the ground."""

    def __init__(self, top: float = 0.0):
        self.top = top

    def add_to(self, spec: mujoco.MjSpec, feet=()) -> None:
        assert set(feet) == set(robot.SOLE_BODIES.values())  # a rigid tile ignores them
        spec.worldbody.add_geom(
            name="tile",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[0.5, 0.5, 0.01],
            pos=[0, 0, self.top - 0.01],
        )


def settle(model, key="stable", seconds=1.0):
    data = mujoco.MjData(model)
    robot.reset(model, data, key)
    mujoco.mj_step(model, data, nstep=int(seconds / model.opt.timestep))
    return data


def test_standing_on_scene_xml():
    """5 s in the stable keyframe: no fall, little drift, all of the weight on
    the two sensors (the pads carry the whole ground load)."""
    m = mujoco.MjModel.from_xml_path(str(scene.SCENE_XML))
    d = mujoco.MjData(m)
    robot.reset(m, d, "stable")
    torso = m.body(robot.TORSO_BODY).id
    z0 = d.xpos[torso, 2]
    n = int(5.0 / m.opt.timestep)
    z = np.empty(n)
    load = np.empty(n)
    for i in range(n):
        mujoco.mj_step(m, d)
        z[i] = d.xpos[torso, 2]
        load[i] = sum(d.sensor(s).data[0] for s in robot.sensor_names())
    assert np.abs(z - z0).max() < 0.005
    up = d.xmat[torso].reshape(3, 3)[:, 2]
    assert up[2] > 0.99  # upright
    weight = mujoco.mj_getTotalmass(m) * -m.opt.gravity[2]
    share = load[-1000:].mean() / weight
    assert share == pytest.approx(1.0, abs=0.05)
    # both feet loaded, evenly
    left, right = (d.sensor(s).data[0] for s in robot.sensor_names())
    assert left == pytest.approx(right, rel=0.05)


def test_build_model_matches_scene_xml():
    m = scene.build_model()
    assert m.nu == 17 and m.nkey == len(robot.KEYFRAMES)
    for name in robot.sensor_names():
        assert m.sensor(name).dim[0] == NOUT
    d = settle(m)
    weight = mujoco.mj_getTotalmass(m) * -m.opt.gravity[2]
    total = sum(d.sensor(s).data[0] for s in robot.sensor_names())
    assert total == pytest.approx(weight, rel=0.01)


@pytest.mark.parametrize("sensor", ["a201-khr3hv-inverting", SensorParams(rm=2.0e4)])
def test_sensor_parameters_reach_the_plugin(sensor):
    m = scene.build_model(sensor=sensor)
    params = sensor if isinstance(sensor, SensorParams) else scene._params(sensor)
    d = settle(m)
    out = d.sensor("left_foot_pressure").data
    expect = steady_state(params, out[0])
    assert out[5] == pytest.approx(float(expect["V_out"]), rel=1e-3)


def test_quad_pads():
    m = scene.build_model(pads="quad")
    names = robot.sensor_names("quad")
    assert len(names) == 8
    assert "left_foot_pressure_toe_inner" in names
    for s in robot.SIDES:
        with pytest.raises(KeyError):
            m.sensor(f"{s}_foot_pressure")
    d = settle(m)
    weight = mujoco.mj_getTotalmass(m) * -m.opt.gravity[2]
    forces = np.array([d.sensor(n).data[0] for n in names])
    assert np.all(forces > 0)
    assert forces.sum() == pytest.approx(weight, rel=0.01)
    # the centre of pressure lies between the toe and heel pads of each foot
    for side in robot.SIDES:
        f = np.array(
            [d.sensor(f"{side}_foot_pressure_{p}").data[0] for p in robot.QUAD_PADS]
        )
        x = np.array(
            [
                d.site(robot.pad_site(f"{side}_foot_pressure_{p}")).xpos[0]
                for p in robot.QUAD_PADS
            ]
        )
        cop = f @ x / f.sum()
        assert x.min() < cop < x.max()
    # inner pads are nearer the body's midline than outer ones
    y_in = d.site("left_foot_pad_toe_inner").xpos[1]
    y_out = d.site("left_foot_pad_toe_outer").xpos[1]
    assert 0 < y_in < y_out
    y_in = d.site("right_foot_pad_toe_inner").xpos[1]
    y_out = d.site("right_foot_pad_toe_outer").xpos[1]
    assert 0 > y_in > y_out


def test_terrain_replaces_the_floor():
    spec = scene.build_spec(terrain=TileTerrain(top=0.0))
    m = spec.compile()
    with pytest.raises(KeyError):
        m.geom(scene.FLOOR_GEOM)
    d = settle(m)
    assert abs(d.xpos[m.body(robot.TORSO_BODY).id, 2] - robot.STANDING_HEIGHT) < 0.002
    total = sum(d.sensor(s).data[0] for s in robot.sensor_names())
    assert total == pytest.approx(mujoco.mj_getTotalmass(m) * 9.81, rel=0.01)


def test_bad_arguments():
    with pytest.raises(ValueError, match="pads"):
        scene.build_spec(pads="triple")
    with pytest.raises(ValueError, match="preset"):
        scene.build_spec(sensor="no-such-preset")
    with pytest.raises(TypeError):
        scene.build_spec(sensor=3)


def test_runs_in_batch():
    """The speed limit and the sensors use no Python callbacks: Batch takes the
    model."""
    import mujoco.batch as batch  # pinned with mujoco: never absent

    m = scene.build_model()
    sim = batch.Batch(m, 2, 1)
    d = mujoco.MjData(m)
    robot.reset(m, d, "stable")
    sim.bind("qpos")[:] = d.qpos
    sim.bind("ctrl")[:] = d.ctrl
    sensordata = sim.bind("sensordata")  # outputs are copied only once bound
    sim.step(nstep=500)
    mujoco.mj_step(m, d, nstep=500)
    np.testing.assert_allclose(sim.bind("qpos"), np.tile(d.qpos, (2, 1)), atol=1e-12)
    np.testing.assert_allclose(sensordata[1], d.sensordata, rtol=1e-9)


@pytest.mark.parametrize("name", ["smooth-soft", "non-smooth-soft", "non-smooth-hard"])
def test_each_foot_has_its_own_ground_spring(name):
    """Standing 2 s: each foot's spring is compressed by its own load / k_g,
    and the pad reading is steady (< 1 % between 10 ms control samples once
    settled: after 0.2 s on flat ground, 1 s on bumps): no edge or split
    under the feet, and on a height field no contact set truncated at
    MuJoCo's 50 per geom pair."""
    t = terrains.get(name)
    m = scene.build_model(terrain=t)
    d = mujoco.MjData(m)
    robot.reset(m, d, "stable")
    names = robot.sensor_names()
    samples = []
    pair_max = 0
    for _ in range(200):
        mujoco.mj_step(m, d, nstep=10)
        samples.append([d.sensor(n).data[0] for n in names])
        pairs = {}
        for c in d.contact[: d.ncon]:
            pairs[c.geom1, c.geom2] = pairs.get((c.geom1, c.geom2), 0) + 1
        pair_max = max([pair_max, *pairs.values()])
    assert pair_max < 50
    f = np.array(samples)
    # settled after 0.2 s on flat ground; a robot on bumps rocks into place
    start = 20 if t.kind == "flat" else 100
    assert np.all(np.abs(np.diff(f[start:], axis=0)) < 0.01 * f[start + 1 :])
    for side, load in zip(robot.SIDES, f[-1], strict=True):
        q = d.joint(f"terrain_{robot.SOLE_BODIES[side]}_z").qpos[0]
        assert q == pytest.approx(load / t.stiffness, rel=0.02)
    assert f[-1].sum() == pytest.approx(mujoco.mj_getTotalmass(m) * 9.81, rel=0.01)


def _same_model(a, b):
    for f in ("geom_size", "geom_pos", "jnt_stiffness", "dof_damping", "body_mass"):
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f), err_msg=f)
    np.testing.assert_array_equal(a.hfield_data, b.hfield_data)


def test_terrain_by_preset_name_or_toml_path(tmp_path):
    """terrain= takes what the CLI and EpisodeConfig take: a preset name or a
    .toml path (khr3hv.terrains.get), and builds the same scene."""
    m = scene.build_model(terrain="non-smooth-soft")
    _same_model(m, scene.build_model(terrain=terrains.get("non-smooth-soft")))
    assert m.nhfield == 1 and m.ngeom > 0
    toml = tmp_path / "stiff.toml"
    toml.write_text('preset = "smooth-soft"\nstiffness = 20000.0\n')
    for path in (toml, str(toml)):
        mt = scene.build_model(terrain=path)
        _same_model(mt, scene.build_model(terrain=terrains.load_toml(toml)))
        # the two sole springs carry the file's stiffness, not the preset's
        assert sorted(mt.jnt_stiffness[mt.jnt_stiffness > 0]) == [2e4, 2e4]
    soft = scene.build_spec(terrain="smooth-soft").compile()
    assert sorted(soft.jnt_stiffness[soft.jnt_stiffness > 0]) == [5e3, 5e3]
    with pytest.raises(ValueError, match="unknown"):
        scene.build_model(terrain="no-such-terrain")
