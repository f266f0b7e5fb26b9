"""The khr3hv.flexiforce plugin against independent oracles."""

import dataclasses
import math
import sys

import mujoco
import mujoco.batch
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from khr3hv import sensor

G = 9.81
FF = sensor.OUTPUTS.index


def block_spec(
    *,
    mass=1.4,
    params=None,
    site_size=(0.026, 0.021, 0.012),
    site_pos=(0, 0, 0),
    height=0.0101,
    touch=True,
):
    """A 50 x 40 mm block on a plane with a FlexiForce (and a touch) sensor."""
    spec = mujoco.MjSpec()
    spec.option.timestep = 1e-3
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[1, 1, 0.1])
    body = spec.worldbody.add_body(name="block", pos=[0, 0, height])
    body.add_freejoint()
    body.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.025, 0.02, 0.01], mass=mass)
    body.add_site(
        name="pad", type=mujoco.mjtGeom.mjGEOM_BOX, size=site_size, pos=site_pos
    )
    sensor.add_flexiforce(spec, name="ff", site="pad", params=params)
    if touch:
        spec.add_sensor(
            name="touch",
            type=mujoco.mjtSensor.mjSENS_TOUCH,
            objtype=mujoco.mjtObj.mjOBJ_SITE,
            objname="pad",
        )
    return spec


def run(model, nstep, force=None):
    """Step; return per-step sensordata and the plugin state after each step.

    force(t) is a downward force [N] pushed on the block's centre.
    """
    data = mujoco.MjData(model)
    out = np.empty((nstep, model.nsensordata))
    state = np.empty((nstep, 2))
    for k in range(nstep):
        if force is not None:
            data.xfrc_applied[1, 2] = -force(data.time)
        mujoco.mj_step(model, data)
        out[k] = data.sensordata
        state[k] = data.plugin_state[:2]
    return out, state


# soft, underdamped: the sensor's dynamics are resolved by the 1 ms step
SLOW = sensor.SensorParams(ms=0.05, bs=2.0, ks=2.0e4, kn=2.0e14)


def film_load(model, data, site):
    """Independent oracle for f_press: contact forces on the site's body from
    contacts whose ray hits the site (the touch rule), projected on the
    site's z axis, summed, compression positive."""
    body = model.site_bodyid[site]
    axis = data.site_xmat[site].reshape(3, 3)[:, 2]
    total = 0.0
    for j in range(data.ncon):
        con = data.contact[j]
        b = [model.geom_bodyid[g] if g >= 0 else -1 for g in con.geom]
        if con.efc_address < 0 or body not in b:
            continue
        f = np.zeros(6)
        mujoco.mj_contactForce(model, data, j, f)
        if f[0] <= 0:
            continue
        frame = con.frame.reshape(3, 3)
        sign = 1.0 if body == b[1] else -1.0
        ray = -sign * frame[0]
        hit = mujoco.mju_rayGeom(
            data.site_xpos[site],
            data.site_xmat[site],
            model.site_size[site],
            con.pos,
            ray,
            model.site_type[site],
            None,
        )
        if hit >= 0:
            total += sign * (frame.T @ f[:3]) @ axis
    return max(total, 0.0)


def test_fpress_is_the_load_through_the_film():
    # the site covers half of the block, the block tips and bounces: contacts
    # come and go, some inside and some outside the zone, tilted against the
    # film, with friction
    spec = block_spec(site_size=(0.0125, 0.02, 0.012), site_pos=(0.0125, 0, 0))
    spec.bodies[1].quat = [0.995, 0.07, 0.05, 0]
    spec.bodies[1].pos = [0, 0, 0.05]
    model = spec.compile()
    data = mujoco.MjData(model)
    site = model.site("pad").id
    f_press, want, touch = [], [], []
    for _ in range(1500):
        data.xfrc_applied[1, 2] = -8 * (1 + np.sin(20 * data.time))
        mujoco.mj_step(model, data)
        f_press.append(data.sensordata[FF("f_press")])
        touch.append(data.sensordata[-1])
        want.append(film_load(model, data, site))
    f_press, want, touch = map(np.array, (f_press, want, touch))
    assert np.count_nonzero(want) > 1000
    assert 0 < np.count_nonzero(want != want.max()) and want.max() > 5
    np.testing.assert_allclose(f_press, want, rtol=1e-12, atol=1e-12)
    # tilted contacts: not the sum of normal forces (touch)
    assert np.abs(f_press - touch).max() > 0.05


def test_fpress_equals_touch_on_flat_contact():
    # a level block on a plane: all contact normals along the film's axis
    model = block_spec().compile()
    out, _ = run(model, 1500, force=lambda t: 8 * (1 + np.sin(20 * t)))
    f_press, touch = out[:, FF("f_press")], out[:, -1]
    assert touch.max() > 20 and np.count_nonzero(touch) > 1400
    np.testing.assert_allclose(f_press, touch, rtol=1e-9, atol=1e-9)


def test_side_squeeze_is_not_load():
    """A block resting in a 120 deg V-groove on its two bottom edges: the
    contact normals lean 30 deg, so touch reads about m g / cos 30 deg; the
    film carries the weight, m g."""
    spec = block_spec(height=0.03)
    plane = spec.worldbody.geoms[0]
    plane.pos = [0, 0, -1]  # out of the way
    for sign in (1, -1):
        a = sign * np.radians(30)  # surface rises outward, through y = +-20 mm
        n = np.array([0, -np.sin(a), np.cos(a)])  # surface normal
        t = np.array([0, np.cos(a), np.sin(a)])  # up the slope, outward
        spec.worldbody.add_geom(
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[0.1, 0.05, 0.005],
            pos=np.array([0, sign * 0.02, 0]) + sign * 0.04 * t - 0.005 * n,
            quat=[np.cos(a / 2), np.sin(a / 2), 0, 0],
        )
    model = spec.compile()
    out, _ = run(model, 2000)
    f_press, touch = out[-1, FF("f_press")], out[-1, -1]
    weight = 1.4 * G
    assert f_press == pytest.approx(weight, rel=0.02)
    assert touch > 1.08 * weight


@pytest.mark.parametrize("mass", [0.3, 1.4, 2.0])
def test_steady_state_matches_static_equations(mass):
    params = sensor.SensorParams()
    model = block_spec(mass=mass).compile()
    out, state = run(model, 1500)
    last = out[-1]
    force = mass * G
    assert last[FF("f_press")] == pytest.approx(force, rel=1e-6)
    # root of ks z + kn z^3 = m g, found here by Newton, independent of Cardano
    z = force / params.ks
    for _ in range(50):
        z -= (params.ks * z + params.kn * z**3 - force) / (
            params.ks + 3 * params.kn * z**2
        )
    assert last[FF("z")] == pytest.approx(z, rel=1e-6)
    want = sensor.steady_state(params, force)
    for name in sensor.OUTPUTS:
        assert last[FF(name)] == pytest.approx(
            float(want[name]), rel=1e-6, abs=1e-12
        ), name
    # eq. (2) and (3) written out once more by hand
    L, H, W, Y = params.length, params.height, params.width, params.young
    sigma = 96 / 5 * H * W * Y / L**4 * (z**2 - L * z)
    r = params.r0 * (1 + params.pi * sigma)
    assert last[FF("sigma")] == pytest.approx(sigma, rel=1e-6)
    assert last[FF("R")] == pytest.approx(r, rel=1e-6)
    assert last[FF("V_sensor")] == pytest.approx(params.current * r, rel=1e-6)
    assert last[FF("V_out")] == pytest.approx(
        params.supply * params.rm / (params.rm + r)
    )
    assert last[FF("saturated")] == 0


def reference_z(params, forces, dt, z0=(0.0, 0.0)):
    """Eq. (1) by scipy Radau, force held over each step as the plugin holds it."""
    m, b, k, kn = params.ms, params.bs, params.ks, params.kn
    x = np.array(z0, dtype=float)
    zs = np.empty(len(forces))
    for i, f in enumerate(forces):
        sol = solve_ivp(
            lambda t, y, f=f: [y[1], (f - b * y[1] - k * y[0] - kn * y[0] ** 3) / m],
            (0, dt),
            x,
            method="Radau",
            rtol=1e-8,
            atol=[1e-14, 1e-9],
            jac=lambda t, y: [[0, 1], [-(k + 3 * kn * y[0] ** 2) / m, -b / m]],
        )
        x = sol.y[:, -1]
        zs[i] = x[0]
    return zs


@pytest.mark.slow
@pytest.mark.parametrize("params", [sensor.SensorParams(), SLOW], ids=["stiff", "slow"])
@pytest.mark.parametrize(
    "load",
    [
        lambda t: 20.0 * (t >= 0.04),
        lambda t: 10.0 * (1 - np.cos(2 * np.pi * 8.0 * t)),
    ],
    ids=["step", "periodic"],
)
def test_transient_matches_scipy_radau(params, load):
    spec = block_spec(params=params, touch=False)
    model = spec.compile()
    nstep = 120
    out, state = run(model, nstep, force=load)
    forces = out[:, FF("f_press")]
    assert forces.max() > 15
    z_ref = reference_z(params, forces, model.opt.timestep)
    err = np.max(np.abs(state[:, 0] - z_ref))
    assert err <= 1e-3 * np.max(np.abs(z_ref)), err
    # compute() reports the state that advance() left
    np.testing.assert_array_equal(out[1:, FF("z")], state[:-1, 0])


def test_stiff_sensor_is_stable_far_above_the_step_rate():
    params = sensor.SensorParams(ms=1e-6, bs=1.0, ks=1e9, kn=1e21)
    assert params.natural_frequency * 1e-3 > 1e4
    model = block_spec(params=params, touch=False).compile()
    out, state = run(model, 400, force=lambda t: 15.0 * (t > 0.1))
    assert np.all(np.isfinite(out))
    z_end = sensor.deflection(params, out[-1, FF("f_press")])
    assert state[-1, 0] == pytest.approx(float(z_end), rel=1e-8)


def test_forward_is_idempotent_and_reset_clears_state():
    model = block_spec().compile()
    data = mujoco.MjData(model)
    for _ in range(300):
        mujoco.mj_step(model, data)
    state = data.plugin_state.copy()
    mujoco.mj_forward(model, data)
    first = data.sensordata.copy()
    mujoco.mj_forward(model, data)
    np.testing.assert_array_equal(data.plugin_state, state)
    np.testing.assert_array_equal(data.sensordata, first)
    mujoco.mj_resetData(model, data)
    np.testing.assert_array_equal(data.plugin_state, 0)


def saturation_force(params: sensor.SensorParams) -> float:
    """The static force [N] above which R reaches its floor rmin."""
    from scipy.optimize import brentq

    def excess(f: float) -> float:
        r = float(sensor.steady_state(params, f)["R"][()])
        return r - params.rmin * (1 + 1e-12)

    hi = 1.0
    while excess(hi) > 0:
        hi *= 2
        if hi > 1e9:
            return math.inf
    return brentq(excess, 0.0, hi, xtol=1e-9)


def test_saturation_is_reported_and_R_held_at_floor():
    params = sensor.SensorParams()
    f_sat = saturation_force(params)
    assert 25 < f_sat < 40
    heavy = run(block_spec(mass=1.2 * f_sat / G).compile(), 600)[0][-1]
    assert heavy[FF("saturated")] == 1
    assert heavy[FF("R")] == params.rmin
    assert heavy[FF("V_out")] == pytest.approx(
        params.supply * params.rm / (params.rm + params.rmin)
    )
    light = run(block_spec(mass=0.9 * f_sat / G).compile(), 600)[0][-1]
    assert light[FF("saturated")] == 0 and light[FF("R")] > params.rmin


def test_inverting_circuit():
    params = sensor.preset("a201-khr3hv-inverting")
    out = run(block_spec(params=params).compile(), 600)[0][-1]
    assert out[FF("V_out")] == pytest.approx(params.vt * params.rf / out[FF("R")])


def test_sensor_params_are_the_plugin_keys():
    """SensorParams' numeric fields are the plugin's keys, defaults and zero
    rule read from its table: a key added in C appears in Python."""
    from khr3hv._native import plugin_keys

    keys = plugin_keys()
    fields = {f.name: f.default for f in dataclasses.fields(sensor.SensorParams)}
    assert set(fields) == {*keys, "circuit"}
    for k, (default, zero_ok, _) in keys.items():
        assert fields[k] == default > 0
        if zero_ok and k != "bs":  # bs = 0 fails the damping ratio instead
            assert getattr(sensor.SensorParams(**{k: 0.0}), k) == 0.0
        elif not zero_ok:
            with pytest.raises(ValueError, match=rf"^{k} = 0.0 is out of range"):
                sensor.SensorParams(**{k: 0.0})
    assert {k for k, v in keys.items() if v[1]} == {"bs", "kn", "pi"}
    assert (sensor.F_REF, sensor.OMEGA_MAX, sensor.ZETA_MIN) == (100.0, 1e8, 0.002)
    assert sensor.CIRCUITS == ("divider", "inverting")
    assert fields["circuit"] == sensor.CIRCUITS[0]
    assert {k for k, v in keys.items() if v[2] >= 0} == {"supply", "rm", "vt", "rf"}


def test_plugin_defaults_equal_python_defaults():
    spec = mujoco.MjSpec.from_string(block_spec().to_xml())
    spec.plugins[0].config = {}
    bare = run(spec.compile(), 500)[0]
    full = run(block_spec().compile(), 500)[0]
    np.testing.assert_array_equal(bare, full)


def test_default_preset_readout_over_0_to_20_newton():
    params = sensor.preset(sensor.DEFAULT_PRESET)
    ss = sensor.steady_state(params, np.linspace(0, 20, 201))
    assert np.all(np.diff(ss["V_out"]) > 0)
    assert np.all(ss["R"] > params.rmin) and not ss["saturated"].any()


def test_attach_with_prefix():
    parent = mujoco.MjSpec()
    parent.option.timestep = 1e-3
    parent.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    parent.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[1, 1, 0.1])
    child = block_spec()
    child.delete(child.geoms[0])  # the child's own floor
    parent.attach(child, prefix="robot/", frame=parent.worldbody.add_frame())
    model = parent.compile()
    assert model.sensor("robot/ff").dim[0] == sensor.NOUT
    single = run(block_spec().compile(), 600)[0]
    attached = run(model, 600)[0]
    np.testing.assert_allclose(attached, single, rtol=1e-12, atol=1e-15)


def _batch_models(param_sets):
    return [block_spec(params=p, touch=False).compile() for p in param_sets]


def test_batch_identical_to_single_runs_with_per_simulation_params():
    params = [
        sensor.SensorParams(),
        SLOW,
        sensor.SensorParams(ks=3e7, pi=1e-6),
        sensor.SensorParams(circuit="inverting", rf=2e4),
    ]
    models = _batch_models(params)
    nstep = 300
    batch = mujoco.batch.Batch(models[0], nsim=len(models), nthread=2)
    batch.set_models(models)
    sensordata = batch.bind("sensordata")
    got = np.empty((nstep, len(models), models[0].nsensordata))
    for k in range(nstep):
        batch.step()
        got[k] = sensordata
    for i, m in enumerate(models):
        want = run(m, nstep)[0]
        np.testing.assert_array_equal(got[:, i], want, err_msg=f"simulation {i}")
    # the parameters did make a difference
    assert not np.array_equal(got[-1, 0], got[-1, 2])


def test_batch_many_threads_same_model():
    model = block_spec(touch=False).compile()
    batch = mujoco.batch.Batch(model, nsim=8, nthread=4)
    bound = batch.bind("sensordata")  # derived fields fill on the next call
    batch.step(nstep=200)
    sd = bound.copy()
    assert np.all(sd == sd[0])
    want = run(model, 200)[0][-1]
    np.testing.assert_array_equal(sd[0], want)


BAD = [
    ("ks", "-1", "(0, inf)"),
    ("ms", "0", "(0, inf)"),
    ("bs", "-0.1", "[0, inf)"),
    ("young", "abc", "not a number"),
    ("pi", "nan", "[0, inf)"),
    ("r0", "inf", "(0, inf)"),
    ("length", "1e-3x", "not a number"),
    ("circuit", "bridge", "'divider', 'inverting'"),
    ("rf", "1e4", "belongs to circuit 'inverting'"),
    ("rmin", "2e6", "(0, r0)"),
    # subnormal: strtod says ERANGE; not "not a number"
    ("ms", "1e-320", "'1e-320' is out of range: below the smallest normal double"),
    ("bs", "1e-320", "out of range: below the smallest normal double"),
    ("ks", "1e400", "'1e400' is out of range: beyond the largest double"),
    # blank is not the default (an empty value cannot be told from no key)
    ("young", " ", "'young' is empty"),
    ("ks", " \t", "'ks' is empty"),
]


@pytest.mark.parametrize(("key", "value", "message"), BAD)
def test_bad_config_fails_compilation_naming_the_key(key, value, message):
    spec = block_spec()
    config = dict(spec.plugins[0].config)
    config[key] = value
    spec.plugins[0].config = config
    with pytest.raises(ValueError, match=f"'{key}'") as err:
        spec.compile()
    assert message in str(err.value)


def test_unknown_key_fails_compilation():
    xml = (
        block_spec()
        .to_xml()
        .replace(
            '<config key="ms"', '<config key="stiffness" value="1"/>\n<config key="ms"'
        )
    )
    with pytest.raises(ValueError, match="stiffness"):
        mujoco.MjModel.from_xml_string(xml)


@pytest.mark.parametrize("target", ['objtype="body" objname="block"', ""])
def test_sensor_not_on_a_site_fails(target):
    xml = block_spec().to_xml().replace('objtype="site" objname="pad"', target)
    with pytest.raises(ValueError, match="must be attached to a site"):
        mujoco.MjModel.from_xml_string(xml)


def test_missing_site_fails():
    xml = (
        block_spec()
        .to_xml()
        .replace('objname="pad" instance', 'objname="nope" instance')
    )
    with pytest.raises(ValueError, match="nope"):
        mujoco.MjModel.from_xml_string(xml)


@pytest.mark.parametrize(
    ("field", "value"),
    [("ks", -1.0), ("ms", 0.0), ("kn", float("nan")), ("circuit", "x"), ("rm", "5")],
)
def test_python_params_validate(field, value):
    with pytest.raises(ValueError, match=field):
        sensor.SensorParams(**{field: value})


@pytest.mark.parametrize("field", ["ms", "bs", "ks"])
def test_subnormal_refused_in_python_as_in_the_plugin(field):
    with pytest.raises(ValueError, match=f"^{field} = 1e-320 is out of range") as e:
        sensor.SensorParams(**{field: 1e-320})
    assert "smallest normal double" in str(e.value)
    # the smallest normal double itself is a number like any other
    assert sensor.SensorParams(pi=sys.float_info.min).pi == sys.float_info.min


def test_python_params_replace_rejects_unknown_field():
    with pytest.raises(ValueError, match="unknown sensor field"):
        sensor.SensorParams().replace(stiffness=1.0)
    with pytest.raises(ValueError, match="unknown sensor preset"):
        sensor.preset("a999")


# values inside each key's own range that made a 1 ms step take from 6 ms
# (undamped: V_out rings below its unloaded value) to 41 s (kn = 1e40)
STALLING = [
    ({"kn": 1e40}, "'kn' <="),
    ({"bs": 0.0}, "allowed range of 'bs' is ["),
    ({"ms": 1e-9, "bs": 0.0}, "'ms' >="),
]


@pytest.mark.parametrize(("fields", "message"), STALLING)
def test_stalling_dynamics_rejected_in_python(fields, message):
    with pytest.raises(ValueError, match="allowed at") as err:
        sensor.SensorParams(**fields)
    assert message in str(err.value)


@pytest.mark.parametrize(("fields", "message"), STALLING)
def test_stalling_dynamics_fail_compilation_fast(fields, message):
    # the plugin parses its config itself (MJCF need not come from Python)
    spec = block_spec()
    config = dict(spec.plugins[0].config)
    config.update({k: repr(v) for k, v in fields.items()})
    spec.plugins[0].config = config
    # refused at parsing, before any step: no sub-step budget is spent
    with pytest.raises(ValueError, match="allowed at") as err:
        spec.compile()
    assert message in str(err.value)


def edge_params(kn=5e17, zeta=sensor.ZETA_MIN, scale=1 + 1e-9):
    """The fastest, least damped sensor with this kn that is accepted."""
    k = sensor.stiffness_at(1e7, kn, sensor.F_REF)
    ms = k / sensor.OMEGA_MAX**2 * scale
    return sensor.SensorParams(ms=ms, bs=2 * zeta * math.sqrt(ms * k) * scale, kn=kn)


@pytest.mark.parametrize("kn", [0.0, 5e17, 1e24, 1e30])
def test_python_and_plugin_limits_agree(kn):
    ok = edge_params(kn)
    block_spec(params=ok).compile()
    for bad in ({"ms": ok.ms * (1 - 1e-6)}, {"bs": ok.bs * (1 - 1e-6)}):
        with pytest.raises(ValueError, match="allowed at"):
            ok.replace(**bad)
        spec = block_spec(params=ok)
        config = dict(spec.plugins[0].config)
        config.update({k: repr(v) for k, v in bad.items()})
        spec.plugins[0].config = config
        with pytest.raises(ValueError, match="allowed at"):
            spec.compile()


def test_edge_of_the_limits_steps_in_bounded_time():
    # load steps, an impact and a periodic load up to 50 N
    def load(t):
        return (
            15.0 * (0.05 < t < 0.15)
            + 50.0 * (0.2 < t < 0.21)
            + 10 * (1 - np.cos(2 * np.pi * 8 * t)) * (t > 0.25)
        )

    for kn in (5e17, 1e24):
        model = block_spec(params=edge_params(kn), touch=False).compile()
        # the work per step is bounded by the plugin's sub-step budget
        # (MAX_TRIES, counted in the next test), not by a clock: 400 steps
        # end (41 s per step before the limits, ~0.1 ms now)
        out, _ = run(model, 400, force=load)
        assert np.all(np.isfinite(out))


def test_substep_budget_bounds_a_step_and_is_counted():
    # a load 50 x F_REF on the least damped accepted sensor runs out of
    # sub-steps: the step still ends, finite, and plugin_state[2] counts it
    model = block_spec(params=edge_params(5e17), touch=False).compile()
    data = mujoco.MjData(model)
    for _ in range(60):
        mujoco.mj_step(model, data)
    assert data.plugin_state[2] == 0
    for _ in range(40):  # each step ends within its budget, counted below
        data.xfrc_applied[1, 2] = -5000.0
        mujoco.mj_step(model, data)
    assert np.all(np.isfinite(data.plugin_state)) and np.all(
        np.isfinite(data.sensordata)
    )
    assert data.plugin_state[2] > 0
    mujoco.mj_resetData(model, data)
    assert data.plugin_state[2] == 0
